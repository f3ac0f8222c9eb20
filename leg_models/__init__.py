"""leg_models: the paper's leg, as bond-graph models (the generic mechanisms are in :mod:`mechanisms`).

- :mod:`.linkage_leg`: the Linkage Leg (thigh, tibia, foot, tendon, robot body, toe-ground
  model) and its :class:`~bondgraph.model.ModelSpec` with the phases stance, swing and step;
- :mod:`.parameters`: the Linkage Leg's parameter files (``params/case*.json``), checked
  against ``params/leg_parameters.schema.json`` and the parallelogram's rules;
- :mod:`.double_pendulum`, :mod:`.equivalents`, :mod:`.slip`: the double pendulum, the
  floating double pendulum and the SLIP that the simplification leaves;
- :mod:`.rigid_body`: the leg's hip motor (and, for older imports, the rigid-body modules of
  :mod:`mechanisms.rigid_body`); :mod:`.mechanism`, :mod:`.model_file`, :mod:`.chain` name
  what moved to :mod:`mechanisms`;
- ``examples/``: the example model files (:mod:`.examples`).

The numbers the paper lost and the reconstruction that replaces them: ``docs/reconstruction.md``.
"""
