"""Algorithm variants: CAPS-regularised SAC (caps), pink exploration noise (pink), the optional SBX/JAX backend (sbx)."""
