"""Stages of the excite plugin: ``excite.design``, a designed command sequence as a table and files."""

from __future__ import annotations

from typing import Annotated, Literal

import polars as pl
from pydantic import Field

from pipeline import Params, StageContext, Table, data_errors
from plugins.errors import InputError
from plugins.excitation import KINDS, ExcitationSpec
from plugins.excite.bagfile import FORMATS, write_csv, write_twist_bag
from plugins.excite.design import Design, commands, peak

NonNegative = Annotated[float, Field(ge=0)]


class DesignParams(Params):
    """Parameters of excite.design."""

    kind: Literal[KINDS] = Field(  # type: ignore[valid-type]
        "prbs", description="prbs (random binary: most power for a peak), multisine (flat in the band, "
        "nothing outside) or gaussian (band-limited noise: every amplitude too, for polynomial models).",
    )
    amplitude: tuple[NonNegative, NonNegative] = Field(
        description="Per command (v m/s, omega rad/s): the peak (prbs, multisine) or the standard "
        "deviation (gaussian); 0 leaves that command at its offset.",
    )
    band: tuple[NonNegative, Annotated[float, Field(gt=0)]] = Field(
        (0.0, 1.0), description="Frequency band [low, high] in Hz, at most the Nyquist rate rate / 2.",
    )
    rate: float = Field(gt=0, description="Command rate in Hz: the rate the base's controller takes commands at.")
    duration: float = Field(gt=0, description="Length in seconds (round(duration * rate) commands).")
    seed: int = Field(0, ge=0, description="Seed of the signal: the same seed, the same sequence.")
    offset: tuple[float, float] = Field(
        (0.0, 0.0), description="Operating point (v, omega) the signal is added to, e.g. [0.2, 0] drives forward.",
    )
    limits: tuple[Annotated[float, Field(gt=0)], Annotated[float, Field(gt=0)]] | None = Field(
        None, description="The base's limits (v_max, omega_max): a design whose |offset| + peak exceeds "
        "them is refused (peak: three standard deviations for gaussian), never clipped.",
    )
    topic: str = Field("/cmd_vel", min_length=2, pattern=r"^/", description="Topic of the Twist messages.")
    bag: Literal[FORMATS] | None = Field(  # type: ignore[valid-type]
        "ros1", description="Bag to write: ros1 (.bag), ros2 (sqlite3 folder), mcap (ROS 2 MCAP folder); null: none.",
    )
    start: float = Field(0.0, ge=0, description="Log time of the first command in the bag (s).")

    def design(self) -> Design:
        spec = ExcitationSpec(self.kind, tuple(self.amplitude), tuple(self.band))
        return Design(spec, self.rate, self.duration, self.seed, tuple(self.offset),
                      tuple(self.limits) if self.limits else None)


@data_errors(InputError)
def excite_design(inputs: dict[str, Table], params: DesignParams, ctx: StageContext) -> dict[str, Table]:
    """The commands table, and the files to replay: commands.csv and a bag of geometry_msgs/Twist."""
    design = params.design()
    cols = commands(design)
    ctx.files_dir.mkdir(parents=True, exist_ok=True)
    files = [("csv", str(write_csv(ctx.files_dir / "commands.csv", cols)))]
    if params.bag:
        name = "commands.bag" if params.bag == "ros1" else f"commands_{params.bag}"
        path = write_twist_bag(ctx.files_dir / name, cols["t"], cols["v"], cols["omega"], topic=params.topic,
                               fmt=params.bag, start=params.start)
        files.append((params.bag, str(path)))
    for name, value in zip(("v", "omega"), peak(design.spec), strict=True):
        ctx.metric(f"peak_{name}", value)
    ctx.metric("commands", len(cols["t"]))
    meta = {"excitation": {"kind": params.kind, "amplitude": list(params.amplitude), "band": list(params.band),
                           "rate": params.rate, "seed": params.seed, "offset": list(params.offset)}}
    return {"commands": Table(pl.DataFrame(cols), meta=meta),
            "files": Table(pl.DataFrame(files, schema=["format", "path"], orient="row"), meta=meta, files=("path",))}
