"""The command line: ``main`` parses and dispatches, ``commands/`` holds one module per command,
``options`` the options they share. Argument parsing and printing only; the work is the
library's."""
