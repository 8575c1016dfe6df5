"""Built-in plugin: the excite.design stage."""

from pipeline import StageSpec, hookimpl
from plugins.excite.stages import DesignParams, excite_design


@hookimpl
def pipe_register_stages(register):
    register(
        StageSpec(
            name="excite.design",
            func=excite_design,
            params=DesignParams,
            inputs=(),
            outputs=("commands", "files"),
            version="1",
            doc="A designed excitation for a real robot (MATLAB's idinput): a PRBS, multisine or "
            "band-limited Gaussian command sequence, as a table, a CSV and a replayable bag of "
            "geometry_msgs/Twist.",
        )
    )
