"""One error base: every exception class of the package derives from WorkbenchError, no
module raises a bare built-in where a workbench error belongs (the rule of
``workbench/errors.py``), and representative user mistakes raise the documented class, which
is still the built-in it used to be."""
from __future__ import annotations

import ast
import builtins
import importlib
import inspect
import pickle
import pkgutil
from pathlib import Path

import numpy as np
import pytest

import workbench as wb
from workbench import errors

PACKAGE = Path(wb.__file__).resolve().parent
BUILTIN_EXCEPTIONS = {name for name, obj in vars(builtins).items()
                      if isinstance(obj, type) and issubclass(obj, BaseException)}
# Where a Python protocol demands the built-in (errors.py's rule).
PROTOCOL_RAISES = {("__init__.py", "AttributeError")}     # module __getattr__ (PEP 562)
# Files once converted separately (kept as their own cases so a regression names them).
PENDING = ("features/catalogue.py", "features/registry.py", "core/body.py", "retrieval/query.py")


def _modules() -> list[str]:
    return ["workbench"] + [m.name for m in pkgutil.walk_packages([str(PACKAGE)], prefix="workbench.")]


def _builtin_raises(path: Path) -> list[tuple[int, str]]:
    """(line, built-in exception name) of every ``raise Builtin(...)`` / ``raise Builtin``."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Raise) and node.exc is not None:
            target = node.exc.func if isinstance(node.exc, ast.Call) else node.exc
            if isinstance(target, ast.Name) and target.id in BUILTIN_EXCEPTIONS:
                out.append((node.lineno, target.id))
    return sorted(out)


def _rel(path: Path) -> str:
    return path.relative_to(PACKAGE).as_posix()


# ----------------------------------------------------------------------------------------
# the whole namespace
# ----------------------------------------------------------------------------------------
def test_every_exception_class_of_the_package_derives_from_workbench_error():
    seen = {}
    for name in _modules():
        module = importlib.import_module(name)
        for _, obj in inspect.getmembers(module, inspect.isclass):
            if issubclass(obj, BaseException) and obj.__module__.startswith("workbench"):
                seen[f"{obj.__module__}.{obj.__qualname__}"] = obj
    assert len(seen) >= 17, sorted(seen)          # errors.py's classes at least
    bad = sorted(k for k, cls in seen.items() if not issubclass(cls, errors.WorkbenchError))
    assert bad == []


def test_every_error_class_is_a_builtin_too_and_exported_as_wb_name():
    classes = [obj for obj in vars(errors).values()
               if isinstance(obj, type) and issubclass(obj, errors.WorkbenchError)]
    assert len(classes) == 18          # 17 + StudyError (rater studies)
    for cls in classes:
        assert getattr(wb, cls.__name__) is cls, cls
        assert cls.__name__ in wb.__all__
        if cls is not errors.WorkbenchError:
            builtin_bases = [b for b in cls.__mro__ if b.__module__ == "builtins" and b not in
                             (object, BaseException, Exception)]
            assert builtin_bases, f"{cls.__name__} derives from no built-in exception besides Exception"


@pytest.mark.parametrize("path", sorted(p for p in PACKAGE.rglob("*.py") if _rel(p) not in PENDING),
                         ids=_rel)
def test_no_module_raises_a_bare_builtin(path):
    raises = [(line, name) for line, name in _builtin_raises(path) if (_rel(path), name) not in PROTOCOL_RAISES]
    assert raises == [], f"{_rel(path)}: raise a workbench.errors class instead (see its docstring)"


@pytest.mark.parametrize("rel", PENDING)
def test_pending_files_raise_workbench_errors_too(rel):
    assert _builtin_raises(PACKAGE / rel) == []


def test_the_scan_sees_builtin_raises(tmp_path):
    """The AST scan itself: it must catch both call and bare forms, and nothing else."""
    src = tmp_path / "m.py"
    src.write_text("def f(x):\n    if x:\n        raise ValueError('bad')\n    raise KeyError\n"
                   "def g(e):\n    raise e\n\ndef h():\n    raise wb.QueryError('q')\n")
    assert _builtin_raises(src) == [(3, "ValueError"), (4, "KeyError")]


# ----------------------------------------------------------------------------------------
# the classes themselves
# ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("cls, builtin", [
    (errors.UnknownNameError, KeyError), (errors.OutOfRangeError, IndexError),
    (errors.WrongTypeError, TypeError), (errors.MissingPathError, FileNotFoundError),
    (errors.MotionError, ValueError), (errors.TableError, ValueError), (errors.DisplayError, ValueError),
    (errors.QueryError, ValueError), (errors.FeatureError, ValueError), (errors.FetchError, RuntimeError),
])
def test_new_classes_are_caught_by_both_names_and_pickle(cls, builtin):
    err = cls("clip 'x' is not here")
    for catch in (cls, builtin, errors.WorkbenchError):
        with pytest.raises(catch):
            raise err
    back = pickle.loads(pickle.dumps(err))
    assert type(back) is cls and str(back) == str(err)


def test_unknown_name_error_prints_its_message_not_a_quoted_repr():
    assert str(errors.UnknownNameError("no clip 'a/b'")) == "no clip 'a/b'"
    assert str(KeyError("no clip 'a/b'")) == '"no clip \'a/b\'"'       # what KeyError alone prints


# ----------------------------------------------------------------------------------------
# representative raises
# ----------------------------------------------------------------------------------------
def _motion(frames: int = 10) -> wb.Motion:
    sk = wb.Skeleton(joint_names=["hips", "knee"], parents=np.array([-1, 0]),
                     offsets=np.array([[0.0, 0, 0], [0, -1, 0]]),
                     channels=[("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation"),
                               ("Zrotation", "Xrotation", "Yrotation")])
    return wb.Motion.from_euler(sk, np.zeros((frames, 2, 3)), np.zeros((frames, 2, 3)), fps=30.0)


def test_motion_mistakes():
    m = _motion()
    with pytest.raises(wb.WrongTypeError, match=r"frame slice, e.g. m\[10:50\]"):
        m[3]
    with pytest.raises(wb.MotionError, match="fps must be a positive number"):
        m.resample(0)
    with pytest.raises(wb.UnknownNameError, match="no joint named 'Arm'") as info:
        m.skeleton.index("Arm")
    assert isinstance(info.value, KeyError)


def test_index_mistakes():
    from workbench.retrieval.index import InvertedIndex, Query

    index = InvertedIndex.from_arrays(np.array([0, 1, 2]), np.array([0, 0, 0]), np.array([0, 1, 2]),
                                      np.array(["walk"]), np.array([2, 2]))
    with pytest.raises(wb.UnknownNameError, match="'run' is not in the index"):
        index.position("run", 0)
    with pytest.raises(wb.OutOfRangeError, match="has segments 0..2, not 5") as info:
        index.position("walk", 5)
    assert isinstance(info.value, IndexError)
    with pytest.raises(wb.QueryError, match="overlap='x'"):
        Query([[0]], [2, 2], overlap="x")
    with pytest.raises(wb.TableError, match="clip_index outside"):
        InvertedIndex.from_arrays(np.array([0]), np.array([3]), np.array([0]), np.array(["walk"]), np.array([2]))


def test_missing_data_folder(tmp_path):
    with pytest.raises(wb.MissingPathError, match="does not exist") as info:
        wb.build_database(tmp_path / "nothing", tmp_path / "db", progress=False)
    assert isinstance(info.value, FileNotFoundError)


def test_player_argument_of_the_wrong_kind():
    pytest.importorskip("pythreejs")
    with pytest.raises(wb.WrongTypeError, match="argument 0 is a ndarray"):
        wb.play(np.zeros((3, 2, 3)))
