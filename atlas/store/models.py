"""The atlas schema (SQLAlchemy 2 ORM). Version it with SCHEMA_VERSION; migrations in migrations.py."""
from __future__ import annotations

from datetime import datetime

from sqlalchemy import Boolean, DateTime, ForeignKey, Index, Integer, String, Text, UniqueConstraint
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship

SCHEMA_VERSION = 3  # 2: the views atlas_grms, atlas_jump_overs (migrations.VIEWS); 3: entry texts, grms.jump_over_capable (migrations._to_3)


class Base(DeclarativeBase):
    pass


class Meta(Base):
    __tablename__ = "meta"
    name: Mapped[str] = mapped_column(String(64), primary_key=True)
    value: Mapped[str] = mapped_column(Text)


class Run(Base):
    __tablename__ = "runs"
    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    command: Mapped[str] = mapped_column(String(32))
    params: Mapped[str] = mapped_column(Text)  # JSON
    versions: Mapped[str] = mapped_column(Text)  # JSON: package and library versions
    started_at: Mapped[datetime] = mapped_column(DateTime)
    finished_at: Mapped[datetime | None] = mapped_column(DateTime, nullable=True)
    status: Mapped[str] = mapped_column(String(16))  # running, done, failed, interrupted
    stats: Mapped[str | None] = mapped_column(Text, nullable=True)  # JSON


class UnitRow(Base):
    __tablename__ = "units"
    name: Mapped[str] = mapped_column(String(32), primary_key=True)
    kind: Mapped[str] = mapped_column(String(4))
    provenance: Mapped[str] = mapped_column(String(16))
    links: Mapped[int] = mapped_column(Integer)
    graph: Mapped[str] = mapped_column(Text)  # JSON: thin, gears
    gain: Mapped[str] = mapped_column(Text)  # JSON: string or 4 strings


class GRMRow(Base):
    __tablename__ = "grms"
    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    key: Mapped[str] = mapped_column(String(64), unique=True)
    dof: Mapped[int] = mapped_column(Integer)
    links: Mapped[int] = mapped_column(Integer)
    gear_pairs: Mapped[int] = mapped_column(Integer)
    jointed: Mapped[bool] = mapped_column(Boolean)
    jump_over_capable: Mapped[bool] = mapped_column(Boolean)
    pattern: Mapped[str] = mapped_column(String(512))  # zero/non-zero pattern, canonical column order
    graph: Mapped[str] = mapped_column(Text)  # JSON in the examples' schema, canonical numbering
    run_id: Mapped[int | None] = mapped_column(ForeignKey("runs.id"), nullable=True)

    entries: Mapped[list["EntryRow"]] = relationship(back_populates="grm", cascade="all, delete-orphan", order_by="(EntryRow.row, EntryRow.col)")
    decompositions: Mapped[list["DecompositionRow"]] = relationship(back_populates="grm", cascade="all, delete-orphan", order_by="DecompositionRow.digest")
    jump_overs: Mapped[list["JumpOverRow"]] = relationship(back_populates="grm", cascade="all, delete-orphan", order_by="JumpOverRow.ordinal")
    units: Mapped[list["GRMUnitRow"]] = relationship(back_populates="grm", cascade="all, delete-orphan")

    __table_args__ = (
        Index("ix_grms_size", "dof", "links"),
        Index("ix_grms_jointed", "dof", "jointed"),
        Index("ix_grms_jump", "jump_over_capable", "dof"),
        Index("ix_grms_pattern", "dof", "pattern"),
    )


class EntryRow(Base):
    __tablename__ = "matrix_entries"
    grm_id: Mapped[int] = mapped_column(ForeignKey("grms.id", ondelete="CASCADE"), primary_key=True)
    row: Mapped[int] = mapped_column(Integer, primary_key=True)  # 1-based joint
    col: Mapped[int] = mapped_column(Integer, primary_key=True)  # 0-based column (graph.inputs order)
    expr: Mapped[str] = mapped_column(Text)
    cls: Mapped[str] = mapped_column(String(16))  # zero, monomial, can_vanish
    grm: Mapped[GRMRow] = relationship(back_populates="entries")


class DecompositionRow(Base):
    __tablename__ = "decompositions"
    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    grm_id: Mapped[int] = mapped_column(ForeignKey("grms.id", ondelete="CASCADE"))
    digest: Mapped[str] = mapped_column(String(64))  # of the canonical JSON; orders and dedups
    text: Mapped[str] = mapped_column(Text)
    all_disjointed: Mapped[bool] = mapped_column(Boolean)
    data: Mapped[str] = mapped_column(Text)  # JSON: MTLs, units per primary link, ports
    grm: Mapped[GRMRow] = relationship(back_populates="decompositions")
    __table_args__ = (UniqueConstraint("grm_id", "digest", name="uq_decomposition"),)


class GRMUnitRow(Base):
    __tablename__ = "grm_units"
    grm_id: Mapped[int] = mapped_column(ForeignKey("grms.id", ondelete="CASCADE"), primary_key=True)
    unit: Mapped[str] = mapped_column(String(32), primary_key=True)
    grm: Mapped[GRMRow] = relationship(back_populates="units")
    __table_args__ = (Index("ix_grm_units_unit", "unit"),)


class JumpOverRow(Base):
    __tablename__ = "jump_overs"
    grm_id: Mapped[int] = mapped_column(ForeignKey("grms.id", ondelete="CASCADE"), primary_key=True)
    ordinal: Mapped[int] = mapped_column(Integer, primary_key=True)
    joint: Mapped[int] = mapped_column(Integer)
    input: Mapped[int] = mapped_column(Integer)
    data: Mapped[str] = mapped_column(Text)  # JSON object as exported
    grm: Mapped[GRMRow] = relationship(back_populates="jump_overs")
