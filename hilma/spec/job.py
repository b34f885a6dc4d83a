"""One job's resolved spec, as the compiler makes it and every job, env and evaluation receives it."""

from __future__ import annotations

from pydantic import ConfigDict, Field

from hilma.spec.base import NonNegInt, Spec, added_field
from hilma.spec.experiment import Stage
from hilma.spec.gait import GaitSpec
from hilma.spec.residual import ResidualSpec
from hilma.spec.robot import RobotSpec
from hilma.spec.sim import SimSpec
from hilma.spec.suite import Suite


class JobSpec(Spec):
    """The job's stage, the experiment's shared sections, the suites it uses and its inputs' hashes: exactly
    what its hash covers (stored as the job folder's spec.json)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, validate_default=True,
                              validate_by_name=True, validate_by_alias=True, serialize_by_alias=True)

    schema_version: int = Field(alias="schema")
    kind: str
    code_version: int = added_field(1, description="The job kind's code version (hilma.spec.hashing.CODE_VERSIONS).")
    protocol_versions: dict[str, int] = added_field(
        {}, description="An evaluate job's: the code version of each suite kind it runs whose version is above 1 "
        "(hilma.spec.hashing.PROTOCOL_VERSIONS).")
    stage: Stage
    robot: RobotSpec
    sim: SimSpec
    gait: GaitSpec
    residual: ResidualSpec
    seed: NonNegInt = Field(description="The stage's own seed if it sets one, else the experiment's.")
    suites: dict[str, Suite] = Field(description="Every suite the stage names, resolved.")
    inputs: dict[str, str] = Field(description="Needed stage name -> that job's hash.")
    smoke: bool

    def suite(self, name: str) -> Suite:
        return self.suites[name]

    def dump(self) -> dict:
        """The JSON form: what spec.json holds and the hash covers."""
        return self.model_dump(mode="json")
