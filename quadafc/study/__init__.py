"""The paper's comparative study (section IV): runs, tables, figures and the report."""

from quadafc.study.paper import StudyConfig, StudyResult, run_study

__all__ = ["StudyConfig", "StudyResult", "run_study"]
