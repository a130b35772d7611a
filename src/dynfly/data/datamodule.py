"""The LightningDataModule over any :class:`~dynfly.data.source.DataSource`."""

from __future__ import annotations

import lightning.pytorch as pl
from torch.utils.data import DataLoader, Dataset

from dynfly.checks import count
from dynfly.data.source import DataSource
from dynfly.errors import ConfigError


class DynflyDataModule(pl.LightningDataModule):
    """Train / val loaders of a source; ``fraction`` applies to the training split only.

    Batches are dicts with the keys of :mod:`dynfly.data.schema`.
    """

    def __init__(
        self,
        source: DataSource,
        horizon: int = 7,
        history: int = 4,
        batch_size: int = 64,
        eval_batch_size: int | None = None,
        num_workers: int = 0,
        fraction: float = 1.0,
        max_train_samples: int | None = None,
        max_val_samples: int | None = None,
    ) -> None:
        super().__init__()
        for name, value, least in (
            ("horizon", horizon, 2),
            ("history", history, 0),
            ("batch_size", batch_size, 1),
        ):
            count(f"data.{name}", value, least)
        count("data.num_workers", num_workers, 0)
        for name, value in (
            ("eval_batch_size", eval_batch_size),
            ("max_train_samples", max_train_samples),
            ("max_val_samples", max_val_samples),
        ):
            count(f"data.{name}", value, 1, optional=True)
        if isinstance(fraction, bool) or not isinstance(fraction, int | float) or not 0.0 < fraction <= 1.0:
            raise ConfigError(
                f"data.fraction={fraction!r}: the share of the training split to keep, in (0, 1]"
            )
        self.source = source
        self.horizon, self.history = horizon, history
        self.batch_size, self.eval_batch_size = batch_size, eval_batch_size or batch_size
        self.num_workers, self.fraction = num_workers, fraction
        self.max_train_samples, self.max_val_samples = max_train_samples, max_val_samples
        self._datasets: dict[str, Dataset] = {}

    def dataset(self, split: str) -> Dataset:
        if split not in self._datasets:
            fraction = self.fraction if split == "train" else 1.0
            ds = self.source.dataset(split, self.horizon, self.history, fraction)
            limit = {"train": self.max_train_samples, "val": self.max_val_samples}.get(split)
            if limit is not None and len(ds) > limit:
                from torch.utils.data import Subset

                step = len(ds) / limit
                ds = Subset(ds, [int(i * step) for i in range(limit)])
            if len(ds) == 0:
                raise ConfigError(
                    f"data: split {split!r} of source {self.source.name!r} has no samples{self._skipped(split)}"
                )
            self._datasets[split] = ds
        return self._datasets[split]

    def _skipped(self, split: str) -> str:
        """``" (N episodes and M entries were skipped as unreadable: see the warnings above)"``, where the source
        keeps such counts (``summary()``, as the OpenUAV loader does) and skipped any."""
        counts = getattr(self.source, "summary", dict)().get(split, {})
        episodes, entries = counts.get("skipped_episodes", 0), counts.get("skipped_entries", 0)
        if not (episodes or entries):
            return ""
        return (
            f" ({episodes} episodes and {entries} entries were skipped as unreadable: see the warnings above)"
        )

    def setup(self, stage: str | None = None) -> None:
        if stage in (None, "fit"):
            self.dataset("train")
            self.dataset("val")

    def _loader(self, split: str, shuffle: bool, batch_size: int) -> DataLoader:
        return DataLoader(
            self.dataset(split),
            batch_size=batch_size,
            shuffle=shuffle,
            num_workers=self.num_workers,
            persistent_workers=self.num_workers > 0,
            drop_last=False,
        )

    def train_dataloader(self) -> DataLoader:
        return self._loader("train", True, self.batch_size)

    def val_dataloader(self) -> DataLoader:
        return self._loader("val", False, self.eval_batch_size)

    def eval_dataloader(self, split: str) -> DataLoader:
        """Any split in order, at the evaluation batch size (the open-loop test of a world-less source)."""
        return self._loader(split, False, self.eval_batch_size)
