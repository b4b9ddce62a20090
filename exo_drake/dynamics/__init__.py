"""Floor 2: the X2 as SDFormat / MultibodyPlant (``model``, ``plant``), the
whole-body and simplified dynamics (``whole_body``, ``simplified``), the
compiled planar recursion (``kernels``) and the kernel helpers (``jit``)."""
