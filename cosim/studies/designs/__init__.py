"""Which design model a controller is built on: --nominal and --design resolved, robust and
identified designs cached by content, and the identify study."""
