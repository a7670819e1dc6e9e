"""``phri stats``: the paper's statistics on CSV files from any study (objective measures per
trial, Likert answers per condition), writing the tables ``analysis.tables`` defines.

Input problems are errors naming file, line and column, or warnings when the analysis can
still run correctly (missing values, an unbalanced design: then the mixed model runs).
"""

from __future__ import annotations

import argparse
import math
import re
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from analysis.tables import KEY_COLUMNS, StudyTables, study_tables, write_tables
from phri import with_examples
from study.outputs import staged_outputs
from study.questionnaire.items import Questionnaire, load_questionnaire
from study.recording.delimited import read_delimited

LIKERT_KEYS = ("participant", "strategy", "task")
_MISSING = {"", "na", "nan", "n/a", "null", "none"}


def _read_raw(path: Path) -> pd.DataFrame:
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    frame = read_delimited(path, encoding="utf-8-sig", skipinitialspace=True)
    frame.columns = [str(c).strip() for c in frame.columns]
    return frame


def _line(index: int) -> int:
    return index + 2  # header is line 1


def _require_columns(frame: pd.DataFrame, required: Sequence[str], path: Path) -> None:
    missing = [c for c in required if c not in frame.columns]
    if missing:
        raise ValueError(f"{path}: missing column(s) {missing}; the file has {list(frame.columns)}")


def _check_keys(frame: pd.DataFrame, keys: Sequence[str], path: Path) -> None:
    for column in keys:
        for index, value in frame[column].items():
            if not str(value).strip():
                raise ValueError(f"{path}: line {_line(index)}, column {column}: empty value")
            if any(ord(ch) < 32 or ord(ch) == 127 for ch in str(value)):
                raise ValueError(f"{path}: line {_line(index)}, column {column}: {value!r} "
                                 "holds a control character")
        frame[column] = frame[column].str.strip()


def _numbers(frame: pd.DataFrame, column: str, path: Path) -> pd.Series | None:
    """The column as floats (NaN where missing); None when no cell is a number (a text
    column, not a measure); error naming the first bad cell when only some are."""
    values, bad = [], None
    for index, raw in frame[column].items():
        text = str(raw).strip()
        if text.lower() in _MISSING:
            values.append(math.nan)
            continue
        try:
            value = float(text)
        except ValueError:
            bad = bad if bad is not None else (index, text)
            values.append(math.nan)
            continue
        if not math.isfinite(value):
            raise ValueError(
                f"{path}: line {_line(index)}, column {column}: {text!r} is not finite"
            )
        values.append(value)
    series = pd.Series(values, index=frame.index, dtype=float)
    if bad is not None:
        if series.notna().any():
            raise ValueError(
                f"{path}: line {_line(bad[0])}, column {column}: non-numeric value {bad[1]!r}"
            )
        return None
    return series


def _warn_missing(series: pd.Series, column: str, path: Path) -> None:
    if series.isna().any():
        lines = [_line(i) for i in series.index[series.isna()]]
        shown = ", ".join(map(str, lines[:8])) + (" ..." if len(lines) > 8 else "")
        warnings.warn(
            f"{path}: column {column}: {len(lines)} missing value(s) (line {shown}) left out",
            stacklevel=3,
        )


def _canonical(level: str) -> str:
    return re.sub(r"[^0-9a-z]", "", level.lower())


def _check_levels(frame: pd.DataFrame, factors: Sequence[str], path: Path) -> None:
    """Unknown levels: spelling variants of another level, or a level only a minority of
    participants used while other levels were used by all (a typo, not a condition)."""
    n_participants = frame["participant"].nunique()
    for factor in factors:
        by_level = frame.groupby(factor)["participant"].nunique()
        if len(by_level) < 2:
            raise ValueError(
                f"{path}: column {factor}: needs at least two levels, found {list(by_level.index)}"
            )
        groups: dict[str, list[str]] = {}
        for level in by_level.index:
            groups.setdefault(_canonical(level), []).append(level)
        suspects = [
            min(variants, key=lambda lv: by_level[lv])
            for variants in groups.values()
            if len(variants) > 1
        ]
        if by_level.max() == n_participants:
            suspects += [lv for lv in by_level.index if by_level[lv] * 2 < n_participants]
        for level in suspects:
            index = frame.index[frame[factor] == level][0]
            known = [lv for lv in by_level.index if lv != level]
            raise ValueError(
                f"{path}: line {_line(index)}, column {factor}: unknown level {level!r} "
                f"(used by {by_level[level]} of {n_participants} participants; "
                f"the other levels are {known})"
            )


def _check_balance(frame: pd.DataFrame, path: Path, unit: str) -> None:
    cells = frame["strategy"] + ":" + frame["task"]
    counts = pd.crosstab(frame["participant"], cells)
    empty = [(p, c) for p in counts.index for c in counts.columns if counts.loc[p, c] == 0]
    if empty:
        shown = ", ".join(f"{p} {c}" for p, c in empty[:6]) + (" ..." if len(empty) > 6 else "")
        warnings.warn(
            f"{path}: unbalanced: no {unit} for {shown}; the mixed model "
            "(lmer_satterthwaite) runs instead of the block ANOVA",
            stacklevel=3,
        )
    elif counts.to_numpy().min() != counts.to_numpy().max():
        mode = int(pd.Series(counts.to_numpy().ravel()).mode()[0])
        odd = [
            (p, c, counts.loc[p, c])
            for p in counts.index
            for c in counts.columns
            if counts.loc[p, c] != mode
        ]
        shown = ", ".join(f"{p} {c}: {n}" for p, c, n in odd[:6])
        warnings.warn(
            f"{path}: unbalanced: {unit}s per participant and cell differ (most have {mode}; "
            f"{shown}); the mixed model (lmer_satterthwaite) runs instead of the block ANOVA",
            stacklevel=3,
        )


def _check_duplicates(frame: pd.DataFrame, keys: Sequence[str], path: Path) -> None:
    duplicated = frame.duplicated(list(keys), keep=False)
    if duplicated.any():
        rows = frame.index[duplicated]
        first = frame.loc[rows[0], list(keys)].tolist()
        same = [_line(i) for i in rows if frame.loc[i, list(keys)].tolist() == first]
        raise ValueError(
            f"{path}: lines {', '.join(map(str, same))}: the same {'/'.join(keys)} {first} "
            "appears more than once"
        )


def read_trials_csv(path: str | Path) -> tuple[pd.DataFrame, list[str]]:
    """objective.csv: participant, strategy, task, trial, then one column per measure (every
    numeric column other than trial). Returns (frame, measure names)."""
    path = Path(path)
    raw = _read_raw(path)
    _require_columns(raw, KEY_COLUMNS, path)
    _check_keys(raw, KEY_COLUMNS, path)
    for index, value in raw["trial"].items():
        if not re.fullmatch(r"\d+(\.0*)?", value):
            raise ValueError(
                f"{path}: line {_line(index)}, column trial: {value!r} is not a trial number"
            )
    frame = raw[list(KEY_COLUMNS)].copy()
    frame["trial"] = raw["trial"].astype(float).astype(int)
    measures = []
    for column in raw.columns:
        if column in KEY_COLUMNS:
            continue
        values = _numbers(raw, column, path)
        if values is None:
            warnings.warn(f"{path}: column {column} is not numeric; not analysed", stacklevel=2)
            continue
        _warn_missing(values, column, path)
        frame[column] = values
        measures.append(column)
    if not measures:
        raise ValueError(f"{path}: no numeric measure columns besides {list(KEY_COLUMNS)}")
    _check_duplicates(frame, KEY_COLUMNS, path)
    _check_levels(frame, ("strategy", "task"), path)
    _check_balance(frame, path, "trial")
    return frame, measures


def read_likert_csv(path: str | Path, questionnaire: Questionnaire) -> pd.DataFrame:
    """likert.csv: participant, strategy, task, one column per item id, integer answers on
    the questionnaire's scale (1-7)."""
    path = Path(path)
    raw = _read_raw(path)
    _require_columns(raw, [*LIKERT_KEYS, *questionnaire.item_ids], path)
    _check_keys(raw, LIKERT_KEYS, path)
    extra = [c for c in raw.columns if c not in (*LIKERT_KEYS, *questionnaire.item_ids)]
    if extra:
        warnings.warn(
            f"{path}: column(s) {extra} are not questionnaire items; ignored", stacklevel=2
        )
    frame = raw[list(LIKERT_KEYS)].copy()
    lo, hi = questionnaire.scale_min, questionnaire.scale_max
    for item in questionnaire.item_ids:
        values = _numbers(raw, item, path)
        if values is None:  # no number at all: name the first text cell
            texts = raw.index[~raw[item].str.strip().str.lower().isin(_MISSING)]
            raise ValueError(
                f"{path}: line {_line(texts[0])}, column {item}: non-numeric "
                f"value {raw.loc[texts[0], item]!r}"
            )
        for index, value in values.dropna().items():
            if value != round(value) or not lo <= value <= hi:
                raise ValueError(
                    f"{path}: line {_line(index)}, column {item}: {raw.loc[index, item]!r} is "
                    f"not an integer answer on the {lo}-{hi} scale"
                )
        _warn_missing(values, item, path)
        frame[item] = values
    _check_duplicates(frame, LIKERT_KEYS, path)
    _check_levels(frame, ("strategy", "task"), path)
    _check_balance(frame, path, "response")
    return frame


def check_same_levels(trials: pd.DataFrame, likert: pd.DataFrame, likert_path: Path) -> None:
    """Every strategy / task level of the answers must be one the trials use."""
    for factor in ("strategy", "task"):
        known = set(trials[factor])
        for index, level in likert[factor].items():
            if level not in known:
                raise ValueError(
                    f"{likert_path}: line {_line(index)}, column {factor}: unknown level "
                    f"{level!r} (the trials use {sorted(known)})"
                )


def emit_warnings(caught: Sequence[warnings.WarningMessage], command: str, out: Path) -> None:
    """Print the warnings and keep them next to the tables (warnings.txt; out is the
    command's staging folder, so a run without warnings leaves no warnings.txt)."""
    messages = list(dict.fromkeys(str(w.message) for w in caught))
    for message in messages:
        print(f"phri {command}: warning: {message}", file=sys.stderr)
    if messages:
        (out / "warnings.txt").write_text("\n".join(messages) + "\n", encoding="utf-8")


def print_no_statistics(tables: StudyTables, command: str) -> None:
    """The one line saying why there are no statistics (yet), when there are none."""
    if tables.no_statistics:
        print(f"phri {command}: no statistics yet: {tables.no_statistics}")


def run(args: argparse.Namespace) -> int:
    if args.trials is None and args.likert is None:
        raise ValueError("give --trials and/or --likert")
    if args.likert is not None and args.questionnaire is None:
        raise ValueError("--likert needs --questionnaire Q.toml to score the items")
    with staged_outputs(args.out) as outputs, warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        trials, measures = (None, None)
        if args.trials is not None:
            trials, measures = read_trials_csv(args.trials)
        likert = questionnaire = None
        if args.likert is not None:
            questionnaire = load_questionnaire(args.questionnaire)
            likert = read_likert_csv(args.likert, questionnaire)
            if trials is not None:
                check_same_levels(trials, likert, Path(args.likert))
        tables = study_tables(trials, likert, questionnaire, measures=measures, method=args.method)
        written = write_tables(tables, outputs.folder)
        emit_warnings(caught, "stats", outputs.folder)
    print_no_statistics(tables, "stats")
    print(f"wrote {len(written)} files to {args.out}: " + ", ".join(p.name for p in written))
    return 0


def add_method_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--method",
        choices=("auto", "block", "mixed"),
        default="auto",
        help="ANOVA model: block = participant as a block (type III, residual df); mixed = "
        "random intercept with Satterthwaite df; auto (default) = block when balanced, else "
        "mixed",
    )


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "stats",
        help="ANOVA, Tukey HSD and reliability tables from CSV files",
        description="The paper's statistics on objective.csv (participant, strategy, task, "
        "trial, measures...) and likert.csv (participant, strategy, task, item ids...).",
        **with_examples("phri stats --trials objective.csv --likert likert.csv "
                        "--questionnaire Q.toml --out DIR",
                        "phri stats --trials objective.csv --out reports/other-lab"),
    )
    parser.add_argument("--trials", type=Path, help="objective measures, one row per trial")
    parser.add_argument(
        "--likert", type=Path, help="questionnaire answers, one row per participant and condition"
    )
    parser.add_argument("--questionnaire", type=Path, help="TOML with [[questionnaire.items]]")
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    add_method_option(parser)
    parser.set_defaults(func=run)
