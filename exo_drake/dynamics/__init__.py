"""Floor 2: the X2 as SDFormat / MultibodyPlant (``model``, ``plant``), the
whole-body and simplified dynamics (``whole_body``, ``simplified``), the
compiled planar recursion (``kernels``) and the kernel helpers (``jit``)."""


class KernelModeError(RuntimeError):
    """``$EXO_DRAKE_KERNELS`` asks for kernels this process cannot run (a
    value other than auto, jit or aot; aot before the module is built).
    Here, not in ``jit``, so the command line catches it without importing
    the kernels."""
