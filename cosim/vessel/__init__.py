"""vessel"""
