"""The master-slave projection: the numpy reference (projection) and the compiled kernels (kernels) held to it by tests."""
