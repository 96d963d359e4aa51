"""A run's folder, below the stages: the files a run writes and every door reads (brush,
settings, status, snapshots, checkpoint, stop), and the job driver around a stage's run
(checkpoints, stops and signals, the thread count)."""
