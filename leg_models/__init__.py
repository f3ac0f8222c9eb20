"""leg_models: bond-graph models of legged-robot mechanisms, built from the paper's modules.

- :mod:`.rigid_body`: the planar rigid body of Ragusila & Emami (2014), Fig. 1 (blocks A-F),
  point masses, revolute joints, ground pins, joint torques and the hip motor;
- :mod:`.linkage_leg`: the Linkage Leg (thigh, tibia, foot, tendon, robot body, toe-ground
  model) and its :class:`~bondgraph.model.ModelSpec` with the phases stance, swing and step;
- :mod:`.parameters`: the Linkage Leg's parameter files (``params/case*.json``), checked
  against ``params/leg_parameters.schema.json`` and the parallelogram's rules;
- :mod:`.double_pendulum`, :mod:`.equivalents`, :mod:`.slip`: the double pendulum, the
  floating double pendulum and the SLIP that the simplification leaves.

The numbers the paper lost and the reconstruction that replaces them: ``docs/reconstruction.md``.
Only bondgraph, numpy, scipy and the standard library are imported (no codegen, no numba).
"""
