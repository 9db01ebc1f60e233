"""What the API makes from files already written: figures of a record or a
study folder, an MCAP replay, the table of scenario keys."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from auvhunt.api.base import ArgumentError, check_out_folder, file_in_the_way
from auvhunt.engine.record import Record

if TYPE_CHECKING:
    from auvhunt.studies.results import EpisodeMetrics


def read_record(path: str | Path) -> Record:
    """A run record (``record.msgpack``); ArgumentError if it is missing or
    is not one."""
    path = Path(path)
    if not path.is_file():
        raise ArgumentError(f"{path}: file not found")
    try:
        return Record.read(path)
    except ValueError as exc:
        raise ArgumentError(str(exc)) from None


class CutRecord(UserWarning):
    """A record file that ends inside an object: its run was cut short while
    it was written (a crash, a full disk, a copy cut off); what is drawn or
    exported is the ticks before the cut."""


def _drawable(path: str | Path) -> Record:
    """A record with a tick at least, to draw or export; ArgumentError if
    not, CutRecord (a warning) if its file is cut short."""
    import warnings

    rec = read_record(path)
    if not rec.ticks:
        raise ArgumentError(f"{path}: the record holds no tick (the run was cut before "
                            "its first tick): nothing to draw or export")
    if rec.cut:
        warnings.warn(f"{path} ends inside an object (cut short while written): "
                      f"{len(rec.ticks)} ticks read, up to t = {rec.ticks[-1].t:g} s",
                      CutRecord, stacklevel=2)
    return rec


def plot_study(folder: str | Path, out: str | Path | None = None) -> tuple[list[Path], str]:
    """A study's figures from its table, an unfinished study too, into
    ``out`` (default: the folder): a Monte Carlo's ``summary.png``, a sweep's
    ``sweep.png`` (and ``sweep_heatmap.png`` for two axes); the paths and a
    line saying what they show."""
    import json

    from auvhunt.studies.folder import PROVENANCE
    from auvhunt.studies.study import CONTROLLER, StudyError
    from auvhunt.studies.sweep import caption, draw, draw_heatmap, folder_points

    folder = Path(folder)
    try:
        points, done, total = folder_points(folder)
    except StudyError as exc:  # a run's folder named as such (not_a_study)
        raise ArgumentError(str(exc)) from None
    axes = list(json.loads((folder / PROVENANCE).read_text(encoding="utf-8"))["axes"])
    where = Path(out) if out else folder
    check_out_folder(where)
    where.mkdir(parents=True, exist_ok=True)
    partial = f" (partial: {done} of {total} runs)" if done < total else ""
    figure = where / ("summary.png" if axes == [CONTROLLER] else "sweep.png")
    made = caption(folder)
    draw(points, figure, partial, made)
    wrote = [figure]
    if len(points[0]["values"]) == 2:
        draw_heatmap(points, where / "sweep_heatmap.png", partial, made)
        wrote.append(where / "sweep_heatmap.png")
    cut = f"; partial: {done} of {total} runs" if done < total else ""
    return wrote, f"{len(points)} point{'s' * (len(points) != 1)}{cut}"


def _metrics_beside(rec: Record, path: Path) -> EpisodeMetrics | None:
    """The run's metrics beside its record ``path`` when they are this
    record's (the same run and as many steps): metrics.json, or for
    ``NAME.record.msgpack`` (what ``reproduce`` writes) ``NAME_metrics.json``;
    None if there are none or they are another's."""
    import json

    name = path.name.removesuffix(".record.msgpack")
    beside = path.parent / (f"{name}_metrics.json" if name != path.name else "metrics.json")
    try:
        m = json.loads(beside.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    h = rec.header
    same = isinstance(m, dict) and (m.get("scenario"), m.get("controller"), m.get("seed"),
                                    m.get("steps")) == (h.get("name"), h.get("controller"),
                                                        h.get("seed"), len(rec.ticks) - 1)
    return m if same else None  # type: ignore[return-value]


def _record_title(rec: Record, path: str | Path, outcome: bool = True) -> str:
    """The title the run gave its figures, from the record and its folder:
    launched if it has a footer or its folder a launch's files; without the
    outcome unless ``outcome`` (a replay does not tell the end first)."""
    from auvhunt.api.episodes import run_title

    folder = Path(path).parent
    m = _metrics_beside(rec, Path(path))
    launched = (rec.footer is not None or (m is not None and "runtime" in m)
                or (folder / "nodes.json").is_file())
    return run_title(rec, m if outcome else None, launched,
                     m.get("overrides", {}) if m is not None else {})


REPLOT = "auvhunt plot"  # a PNG's Software text: a figure that plot drew


def _replaceable(png: Path) -> bool:
    """Whether ``png`` may be replaced unasked: it is not there, or plot drew it."""
    from PIL import Image

    if not png.exists():
        return True
    try:
        with Image.open(png) as im:
            return im.info.get("Software") == REPLOT
    except (OSError, ValueError):  # not a PNG: not one to replace unasked
        return False


def plot_record(path: str | Path, out: str | Path | None = None,
                force: bool = False) -> list[Path]:
    """``trajectory.png`` and ``detail.png`` of a run record, into ``out``
    (default: the record's folder), titled as the run titled its own figure
    (from the record's footer and the folder's metrics.json). A
    ``trajectory.png`` there that plot did not draw (the run's own) is an
    ArgumentError unless ``force``; one that plot drew is replaced."""
    from auvhunt.studies.plots import detail_figure, trajectory_figure

    rec = _drawable(path)
    where = Path(out) if out else Path(path).parent
    check_out_folder(where)
    figure = where / "trajectory.png"
    if not force and not _replaceable(figure):
        raise ArgumentError(f"{figure}: the run's own figure is there; give --out DIR for "
                            "the figures, or --force to replace it")
    where.mkdir(parents=True, exist_ok=True)
    title, mark = _record_title(rec, path), {"Software": REPLOT}
    m = _metrics_beside(rec, Path(path))
    trajectory_figure(rec, figure, title, mark)
    detail_figure(rec, where / "detail.png", title,
                  None if m is None else m.get("completion_step"), metadata=mark)
    return [figure, where / "detail.png"]


def animate(path: str | Path, target: str | Path) -> int:
    """A replay of a run record as a .gif (or an .mp4, with ffmpeg on the
    PATH), one frame per tick; returns the frame count."""
    import shutil

    from auvhunt.studies.animation import animation

    target = Path(target)
    if target.suffix not in (".gif", ".mp4"):
        raise ArgumentError(f"--animate {target}: give a .gif or .mp4 file")
    if target.suffix == ".mp4" and shutil.which("ffmpeg") is None:
        raise ArgumentError(f"--animate {target}: an MP4 needs ffmpeg on the PATH; "
                            "a .gif needs nothing more")
    from auvhunt.studies.metrics import outcome_text

    rec = _drawable(path)
    m = _metrics_beside(rec, Path(path))  # the outcome, on the last frame only
    return animation(rec, target, _record_title(rec, path, outcome=False),
                     end="" if m is None else outcome_text(m))


def export(path: str | Path, mcap: str | Path, force: bool = False) -> int:
    """A run record as an MCAP file for Foxglove (the scene, metrics, events,
    commands, packets, telemetry and the run's metadata; fleet/recording.py);
    returns the tick count. An earlier export at ``mcap`` is replaced; any
    other file there (a bus recording, which nothing can make again) is an
    ArgumentError unless ``force``."""
    from auvhunt.fleet.recording import export_mcap

    _drawable(path)
    out = Path(mcap)
    if out.suffix != ".mcap":
        raise ArgumentError(f"--mcap {out}: give a .mcap file")
    if out.exists() and not force and not _an_export(out):
        raise ArgumentError(f"--mcap {out}: the file is there and is not an export of a "
                            "record (a bus recording, say); give another name, or --force "
                            "to replace it")
    if (found := file_in_the_way(out.parent)) is not None:
        raise ArgumentError(f"--mcap {out}: {found} is a file, not a folder; give a file "
                            "name in a folder")
    out.parent.mkdir(parents=True, exist_ok=True)
    return export_mcap(Path(path), out)


def _an_export(path: Path) -> bool:
    """Whether ``path`` is an MCAP file that ``export`` wrote (its metadata
    record is named "auvhunt"; a bus recording's is "auvhunt bus")."""
    from mcap.reader import make_reader

    try:
        with open(path, "rb") as fh:
            return any(m.name == "auvhunt" for m in make_reader(fh).iter_metadata())
    except Exception:  # not MCAP, or cut short: not one to replace unasked
        return False


def keys_markdown(plugins: bool = True) -> str:
    """Every scenario key, its unit, default and meaning, as a markdown table;
    ``plugins``: with the keys of the installed and registered plugins."""
    from auvhunt.scenarios.schema import keys_markdown as table

    return table(plugins)


KEYS_HEAD = "| key | unit | default | meaning |"


def write_keys(path: str | Path) -> Path:
    """Replace the key table at the end of the markdown file ``path`` (from its
    header row on) with the current one; the text before it stays."""
    path = Path(path)
    if not path.is_file():
        raise ArgumentError(f"{path}: file not found")
    head = path.read_text(encoding="utf-8").split(KEYS_HEAD)[0]
    path.write_text(head + keys_markdown(plugins=False) + "\n", encoding="utf-8")
    return path
