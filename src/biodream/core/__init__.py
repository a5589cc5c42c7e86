"""The paper's model: LIF neurons (SPEC §2), the two local learning rules (§4, §5), Adam on
batched weights, the agent and the world model, the batch of B realizations and their
worlds (:mod:`~biodream.core.system`), and the phases (awake, dream, plan; §6). Also the
typed config every layer reads. Imports nothing of the layers above it (``run``,
``experiments``, ``diagnostics``, ``interop``, ``cli``) except the file primitives of
:mod:`biodream.run.safe_io`."""
