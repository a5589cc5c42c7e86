"""The run directory and what writes and reads it: the training loop over games
(:mod:`~biodream.run.training`), the directory's files (:mod:`~biodream.run.directory`),
checkpoints, the one verified loader of a run's trained state, the networks of a trained
run, provenance, and the safe file primitives every layer uses (:mod:`~biodream.run.safe_io`)."""
