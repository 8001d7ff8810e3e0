"""Systems of FMUs as other tools write them: simulate a system file, swap a component for one of
our controllers, export the closed loop as SSP/OSP, and run it in libcosim against our master."""
