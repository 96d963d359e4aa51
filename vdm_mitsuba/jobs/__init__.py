"""Stages run as jobs, above the stages and below the doors: the table of stages (stages), the
one check before any run (checks), a recorded run with its status file (recorded), and many
brushes from a prompt file (prompt_file, batch), here or on Ray."""
