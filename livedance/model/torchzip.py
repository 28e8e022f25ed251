"""A reader of ``torch.save``'s zip format without torch: tensors come back as numpy arrays.

``torch.save`` writes a zip archive ``<name>/data.pkl`` (a pickle of the object, each tensor
reduced to ``torch._utils._rebuild_tensor_v2(storage, offset, size, stride, ...)`` and each
storage a persistent id ``("storage", torch.FloatStorage, key, location, numel)``), the raw
bytes of every storage in ``<name>/data/<key>``, and ``<name>/byteorder``. ``load`` unpickles
``data.pkl`` with a restricted unpickler: the only globals it resolves are the tensor rebuild
functions, the storage types (mapped to numpy dtypes), ``collections.OrderedDict`` and torch's
version string; anything else is refused, as ``torch.load(weights_only=True)`` refuses it.

It exists so that starting a dance (``load_dancer``) needs no ``import torch`` (1-1.6 s here);
training and evaluation keep ``torch.load``. ``tests/test_checkpoint.py`` checks that both give
the same arrays for the shipped checkpoints and a tiny one.
"""

from __future__ import annotations

import collections
import os
import pickle
import zipfile

import numpy as np

# torch storage type name -> numpy dtype (little-endian unless the archive says otherwise)
STORAGE_DTYPES: dict[str, str] = {
    "FloatStorage": "f4",
    "DoubleStorage": "f8",
    "HalfStorage": "f2",
    "LongStorage": "i8",
    "IntStorage": "i4",
    "ShortStorage": "i2",
    "CharStorage": "i1",
    "ByteStorage": "u1",
    "BoolStorage": "?",
}


class RefusedGlobal(pickle.UnpicklingError):
    """The pickle names a global this reader does not resolve (``torch.load`` may know it)."""


class TorchVersion(str):
    """torch's version string (a ``str`` subclass some checkpoints hold); read as a str."""

    def __setstate__(self, state: object) -> None:  # pickled str subclasses carry a state
        pass


class _StorageType:
    """Stands for ``torch.<Name>Storage`` in the pickle: just its numpy dtype."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.dtype = STORAGE_DTYPES[name]


def _rebuild_tensor(storage, offset, size, stride, *_rest) -> np.ndarray:
    """``torch._utils._rebuild_tensor_v2`` in numpy: a strided view of the storage, copied."""
    size, stride = tuple(int(s) for s in size), tuple(int(s) for s in stride)
    item = storage.dtype.itemsize
    if any(n == 0 for n in size):
        return np.zeros(size, storage.dtype)
    last = int(offset) + sum((n - 1) * s for n, s in zip(size, stride))
    if offset < 0 or last >= len(storage) or any(s < 0 for s in stride):
        raise pickle.UnpicklingError("a tensor reaches outside its storage")
    view = np.lib.stride_tricks.as_strided(
        storage[int(offset) :], shape=size, strides=[s * item for s in stride]
    )
    return np.array(view)  # own, contiguous, writable


def _rebuild_parameter(data, requires_grad, backward_hooks, *_rest) -> np.ndarray:
    return data


_GLOBALS = {
    ("torch._utils", "_rebuild_tensor_v2"): _rebuild_tensor,
    ("torch._utils", "_rebuild_tensor"): _rebuild_tensor,
    ("torch._utils", "_rebuild_parameter"): _rebuild_parameter,
    ("collections", "OrderedDict"): collections.OrderedDict,
    ("torch.torch_version", "TorchVersion"): TorchVersion,
}


class _Unpickler(pickle.Unpickler):
    def __init__(self, file, archive: zipfile.ZipFile, prefix: str, byteorder: str) -> None:
        super().__init__(file)
        self._zip = archive
        self._prefix = prefix
        self._order = "<" if byteorder == "little" else ">"
        self._storages: dict[str, np.ndarray] = {}

    def find_class(self, module: str, name: str):
        if module == "torch" and name in STORAGE_DTYPES:
            return _StorageType(name)
        try:
            return _GLOBALS[(module, name)]
        except KeyError:
            raise RefusedGlobal(f"{module}.{name} is not allowed here") from None

    def persistent_load(self, pid):
        if not (isinstance(pid, tuple) and len(pid) == 5 and pid[0] == "storage"):
            raise pickle.UnpicklingError(f"unknown persistent id {pid!r}")
        _, stype, key, _location, numel = pid
        if not isinstance(stype, _StorageType):
            raise pickle.UnpicklingError(f"unknown storage type {stype!r}")
        key = str(key)
        if key not in self._storages:
            raw = self._zip.read(f"{self._prefix}data/{key}")
            dtype = np.dtype(stype.dtype).newbyteorder(self._order)
            arr = np.frombuffer(raw, dtype=dtype)
            if len(arr) < int(numel):
                raise pickle.UnpicklingError(f"storage {key} is truncated")
            self._storages[key] = arr.astype(dtype.newbyteorder("="), copy=False)
        return self._storages[key]


def load(path: str | os.PathLike) -> object:
    """The object ``torch.save`` wrote to ``path``, every tensor a numpy array.

    Raises:
        RefusedGlobal: a global other than tensors, storages and plain containers (an
            ``UnpicklingError``).
        pickle.UnpicklingError: a malformed pickle.
        zipfile.BadZipFile, KeyError, EOFError, ValueError: not such an archive, or truncated.
    """
    with zipfile.ZipFile(path) as archive:
        pkl = [n for n in archive.namelist() if n.endswith("data.pkl") and n.count("/") == 1]
        if len(pkl) != 1:
            raise zipfile.BadZipFile("no single <name>/data.pkl in the archive")
        prefix = pkl[0][: -len("data.pkl")]
        try:
            byteorder = archive.read(prefix + "byteorder").decode().strip()
        except KeyError:
            byteorder = "little"  # archives before byteorder was recorded
        with archive.open(pkl[0]) as f:
            obj = _Unpickler(f, archive, prefix, byteorder).load()
    return _plain(obj)


def _plain(obj: object) -> object:
    """OrderedDicts as dicts and torch's version string as a str, recursively."""
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_plain(v) for v in obj]
    if isinstance(obj, tuple):
        return tuple(_plain(v) for v in obj)
    if isinstance(obj, TorchVersion):
        return str(obj)
    return obj


__all__ = ["STORAGE_DTYPES", "RefusedGlobal", "load"]
