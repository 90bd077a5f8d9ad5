import os
from typing import Any, Mapping, Union

MAGIC: str

def read_telemetry_csv(path: Union[str, "os.PathLike[str]"]) -> dict[str, Any]: ...
def write_telemetry_csv(path: Union[str, "os.PathLike[str]"], telemetry: Mapping[str, Any]) -> None: ...
