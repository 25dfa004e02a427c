"""Result tables of a study (``results/<name>/``): Parquet schemas and the one module that writes them."""

from codesign.results.schema import EVALUATIONS_SCHEMA, trials_schema

__all__ = ["EVALUATIONS_SCHEMA", "trials_schema"]
