"""Build of the optional compiled AO casting path (vegbake/bake/ao/_embree3.c).

The metadata lives in pyproject.toml.  The extension needs a C compiler and Debian's
libembree-dev (Embree 3 headers and libembree3); where either is missing the build
of the extension is skipped (``optional=True``) and vegbake casts through embreex
instead (docs/ao.md, "Casting").
"""

from setuptools import Extension, setup

setup(ext_modules=[Extension(
    "vegbake.bake.ao._embree3", ["vegbake/bake/ao/_embree3.c"], libraries=["embree3"],
    extra_compile_args=["-O3", "-std=c99"], optional=True)])
