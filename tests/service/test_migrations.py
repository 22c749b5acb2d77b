"""The Alembic migrations: upgrade from empty, match the models, downgrade to empty."""

from __future__ import annotations

from alembic import command
from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext
from sqlalchemy import inspect

from service.db import alembic_config, get_engine, migrate
from service.models import Base, include_object
from tests.service.conftest import Backend

TABLES = {
    "jobs", "results", "features", "sweeps", "sweep_points", "movements", "movement_features",
}


def test_upgrade_from_empty_then_downgrade(scratch_backend: Backend) -> None:
    url = scratch_backend.database_url
    engine = get_engine(url)
    assert not TABLES & set(inspect(engine).get_table_names())

    migrate(url)
    assert TABLES <= set(inspect(engine).get_table_names())
    with engine.connect() as connection:
        context = MigrationContext.configure(
            connection, opts={"include_object": include_object}
        )
        assert context.get_current_revision() is not None
        assert compare_metadata(context, Base.metadata) == [], "models and migrations differ"

    command.downgrade(alembic_config(url), "base")
    assert not TABLES & set(inspect(engine).get_table_names())

    migrate(url)  # and back up again
    assert TABLES <= set(inspect(engine).get_table_names())
