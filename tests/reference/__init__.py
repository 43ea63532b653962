"""Plain-numpy reference implementations the tests check the compiled kernels against.

They live here, not beside the code they check, because nothing but the tests calls them.
"""
