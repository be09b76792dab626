# Type stubs for the part of mujoco (4.x) that the checked packages call (see [tool.pyright] in pyproject.toml).
# mujoco's bindings are a pybind11 extension that ships no stubs; these declarations are transcribed from the
# extension's own signatures (`help(mujoco.<name>)`). A name the checked code starts to use must be added here. MjModel
# and MjData keep a catch-all `__getattr__` for their hundreds of array fields.
from enum import IntEnum
from typing import Any, Mapping, SupportsIndex, SupportsInt

import numpy as np
from numpy.typing import NDArray

class mjtObj(IntEnum):
    mjOBJ_UNKNOWN = 0
    mjOBJ_BODY = 1
    mjOBJ_XBODY = 2
    mjOBJ_JOINT = 3
    mjOBJ_DOF = 4
    mjOBJ_GEOM = 5
    mjOBJ_SITE = 6

class MjModel:
    nq: int
    nv: int
    nu: int
    nbody: int
    @staticmethod
    def from_xml_string(xml: str, assets: Mapping[str, bytes] | None = None) -> MjModel: ...
    def __getattr__(self, name: str) -> Any: ...

class MjData:
    def __init__(self, model: MjModel) -> None: ...
    def __getattr__(self, name: str) -> Any: ...

def mj_name2id(m: MjModel, type: SupportsInt | SupportsIndex, name: str) -> int: ...
def mj_forward(m: MjModel, d: MjData) -> None: ...
def mj_fullM(m: MjModel, d: MjData, dst: NDArray[np.float64]) -> None: ...
def mju_mat2Quat(quat: NDArray[np.float64], mat: NDArray[np.float64]) -> None: ...
