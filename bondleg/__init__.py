"""bondleg: the command line and the study that tie bondgraph, codegen, leg_models and reduction together."""
