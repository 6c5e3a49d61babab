"""Builds the mastsim Python module with the project's own CMake for `pip install .`
(pyproject.toml, docs/python.md "Installing with pip").

The extension and the OpenImageIO module it loads on first use (libmastsim_oiio.so, found beside
the extension: io/image_io.cpp) are built in build-pip/ (or in MASTSIM_BUILD_DIR, an existing
build folder, which is then only brought up to date) and copied into the wheel.
"""
import os
import shutil
import subprocess
import sys
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

ROOT = Path(__file__).resolve().parent


class CMakeBuild(build_ext):
    def build_extension(self, ext):
        build = Path(os.environ.get("MASTSIM_BUILD_DIR", ROOT / "build-pip")).resolve()
        if not (build / "CMakeCache.txt").exists():
            subprocess.run(["cmake", "-S", str(ROOT), "-B", str(build), "-G", "Ninja", "-DCMAKE_BUILD_TYPE=Release",
                            "-DMASTSIM_BUILD_TESTS=OFF", "-DMASTSIM_BUILD_BENCH=OFF", "-DMASTSIM_BUILD_PYTHON=ON",
                            f"-DPython_EXECUTABLE={sys.executable}"], check=True)
        subprocess.run(["cmake", "--build", str(build), "--target", "mastsim_python", "mastsim_oiio"], check=True)
        built = sorted((build / "python").glob("mastsim*.so"))
        if not built:
            raise RuntimeError(f"the mastsim module was not built in {build / 'python'}")
        dest = Path(self.get_ext_fullpath(ext.name))
        dest.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(built[0], dest)
        shutil.copyfile(build / "libmastsim_oiio.so", dest.parent / "libmastsim_oiio.so")


# setuptools' own build folders under build-pip/, away from CMake's build/ and the source tree.
(ROOT / "build-pip" / "setuptools").mkdir(parents=True, exist_ok=True)
setup(ext_modules=[Extension("mastsim", sources=[])], cmdclass={"build_ext": CMakeBuild},
      options={"build": {"build_base": str(ROOT / "build-pip" / "setuptools")},
               "egg_info": {"egg_base": str(ROOT / "build-pip")}})
