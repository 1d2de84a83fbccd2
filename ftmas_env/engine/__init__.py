"""The batched engine: B copies of a scenario's followers and leader, stepped exactly, with the perturbation
seam. Every face (``ftmas_env.env``, ``centralized``, ``vector``) is a thin layer over ``core.BatchedFTMAS``.

API (stable names the faces, the baselines, the trainers and user code may use):

  core.BatchedFTMAS            the engine: reset, step, observe, state; arrays (B, N, dim)
  core.INITIAL_CONDITION_KEYS  the explicit initial conditions ``reset`` accepts
  layout.state_slices          slices of the global state vector ``BatchedFTMAS.state()``
  layout.engine_bytes          the memory an engine of B envs will allocate, before allocating it
  observations.ObservationLayout, layout.observation_blocks
                               the named blocks of one follower's observation, their shapes and bounds
  pipeline.STAGES, pipeline.StepContext, pipeline.Link
                               the declared stages of a step, the one argument of every hook, the channel's
                               decisions
  perturbations                the seam: ``Perturbation``, ``register_perturbation``, the specs
                               (``docs/PERTURBATIONS.md``)

(The exact ZOH pair and the batch-size-independent row product are ``ftmas_env.linalg``'s.)

Engine-private (may change without notice): the buffer layout's offsets and index arrays
(``layout.BufferLayout``), the channel state (``channel``), the observation gather (``observations.
ObservationBuilder``), the compiled kernels and their options (``compiled``), numpy's BLAS calls of the kernels
(``blas``), the counter-based streams (``streams``), the simulator's row maps, the fused step
(``fused``). ``draws.register_draw`` is API for a new channel or dynamics kind (``docs/PERTURBATIONS.md``).

Modules, each with one job: ``layout`` (every offset and byte count), ``simulator`` (exact ZOH of the rows),
``channel`` (history ring and receiver slots), ``observations`` (the observation blocks and their gather),
``streams`` (counter-based random numbers of the perturbations), ``compiled`` (numba options and cache),
``blas`` (numpy's own row and dot products, for the kernels), ``pipeline`` (the stages and the hooks'
context), ``perturbations`` (the kinds), ``draws`` (the channel kinds' hooks as compiled draws that the
fused kernel runs), ``fused`` (the step as one kernel), ``core`` (the step that walks the stages). This package
imports nothing at import time, so that ``ftmas_env.scenario`` can import ``perturbations`` without importing the
engine.
"""
