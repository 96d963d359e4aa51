"""Runs of a stage as jobs: the run folder every door reads (folder), the one check before any
run (checks), a recorded run with its status file (recorded), and many brushes from a prompt
file (prompt_file, batch), here or on Ray."""
