"""Reproductions of the paper's numerical examples, shared by the example
scripts, the tests and the command line."""

from ..records import ExampleResult, PaperComparison

__all__ = ["ExampleResult", "PaperComparison"]
