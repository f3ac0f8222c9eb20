"""mechanisms: planar mechanisms described by their parts, compiled into bond graphs.

A generic layer above :mod:`bondgraph` (it knows no particular model):

- :mod:`.parts`: the parts of a mechanism (bodies, joints, springs, dampers, torques, forces,
  contacts, initial states, events) as the user gives them;
- :mod:`.joints`: one class per joint type (revolute, prismatic) with what each type does
  for the kinematics, the names of expressions and the bond graph;
- :mod:`.mechanism`: :class:`~mechanisms.mechanism.Mechanism`, the assembly of the parts
  (checks, the position level, the derived system);
- :mod:`.parameters`: the one evaluation of parameter defaults (derived masses and
  inertias included);
- :mod:`.kinematics`: tree, loops, the choice of states, numeric kinematics;
- :mod:`.assembly`: consistent configurations (Newton on the loops, assembly modes);
- :mod:`.build`: the bond graph from the rigid-body modules (:mod:`.rigid_body`);
- :mod:`.model_file`, :mod:`.hybrid_file`: TOML model files and their hybrid phases;
- :mod:`.contacts`, :mod:`.impacts`: unilateral contacts, spring legs, plastic impacts;
- :mod:`.energy`, :mod:`.scene`, :mod:`.chain`: energy roles, drawings, N-link chains.

Importing the package loads nothing else (no sympy, no numpy).
"""
