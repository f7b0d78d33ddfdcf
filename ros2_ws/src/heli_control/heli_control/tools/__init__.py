"""heli_control.tools: command-line entry points only; no library module imports them."""
