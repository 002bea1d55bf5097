"""Transitions (s, a, s') collected episode by episode, with a held-out split by episode.

Whole episodes are held out (not random transitions) because consecutive transitions of
one episode are nearly copies of each other: a random split would measure memory, not
prediction on unseen motion. Which episodes are held out depends only on their index, so
the split is the same on every run and does not change when episodes are added.
"""

from __future__ import annotations

import math
import os
import zipfile
from typing import NamedTuple

import numpy as np

#: Version of the ``.npz`` layout written by ``TransitionDataset.save``.
DATASET_FORMAT_VERSION = 2


class TransitionArrays(NamedTuple):
    """Aligned float32 arrays: states (N, S), actions (N, A), next_states (N, S)."""

    states: np.ndarray
    actions: np.ndarray
    next_states: np.ndarray

    @property
    def num_transitions(self) -> int:
        """The number of rows (``len`` of the tuple is 3, its fields)."""
        return int(self.states.shape[0])


class TransitionDataset:
    """A growing set of transitions, stored per episode, with a deterministic split.

    Episode ``i`` (0-based) is held out when ``floor((i + 1) * heldout_fraction)`` exceeds
    ``floor(i * heldout_fraction)``: with fraction 0.1 that is episodes 9, 19, 29, ...; with
    0.25 episodes 3, 7, 11, .... Episode 0 is always a training episode, so there is at
    least one as soon as there is any episode. Saved as float32 (float16 would cost joint
    angles ~1e-3 rad, as large as one step's change).
    """

    def __init__(self, state_dim: int, action_dim: int, *, heldout_fraction: float = 0.1) -> None:
        if state_dim < 1 or action_dim < 1:
            raise ValueError("state_dim and action_dim must be positive")
        if not 0.0 <= heldout_fraction < 1.0:
            raise ValueError(f"heldout_fraction must be in [0, 1), got {heldout_fraction}")
        self.state_dim = int(state_dim)
        self.action_dim = int(action_dim)
        self.heldout_fraction = float(heldout_fraction)
        self._episodes: list[TransitionArrays] = []
        self._cache: dict[str, TransitionArrays] = {}

    def __len__(self) -> int:
        """The number of transitions in all episodes."""
        return sum(episode.num_transitions for episode in self._episodes)

    def __repr__(self) -> str:
        return (
            f"TransitionDataset(state_dim={self.state_dim}, action_dim={self.action_dim}, "
            f"episodes={self.num_episodes}, transitions={len(self)})"
        )

    @property
    def num_episodes(self) -> int:
        """The number of episodes added."""
        return len(self._episodes)

    @property
    def episode_lengths(self) -> list[int]:
        """Transitions per episode, in the order added."""
        return [episode.num_transitions for episode in self._episodes]

    def is_heldout(self, episode_index: int) -> bool:
        """Whether episode ``episode_index`` belongs to the held-out split."""
        fraction = self.heldout_fraction
        # A tiny slack keeps e.g. 10 * 0.1 from rounding just below 1.
        return math.floor((episode_index + 1) * fraction + 1e-9) > math.floor(
            episode_index * fraction + 1e-9
        )

    def add_episode(
        self,
        states: np.ndarray,
        actions: np.ndarray,
        next_states: np.ndarray | None = None,
    ) -> None:
        """Add one episode (copied).

        Either ``states`` has T + 1 rows (s_0 .. s_T) and ``actions`` T rows, or
        ``next_states`` is given with T rows like ``states``. T must be at least 1.
        """
        states = _float_array(states, "states", self.state_dim)
        actions = _float_array(actions, "actions", self.action_dim)
        if next_states is None:
            if states.shape[0] != actions.shape[0] + 1:
                raise ValueError(
                    f"without next_states, states need one row more than actions; got "
                    f"{states.shape[0]} states and {actions.shape[0]} actions"
                )
            next_states = states[1:]
            states = states[:-1]
        else:
            next_states = _float_array(next_states, "next_states", self.state_dim)
            if not states.shape[0] == actions.shape[0] == next_states.shape[0]:
                raise ValueError(
                    "states, actions and next_states need the same number of rows; got "
                    f"{states.shape[0]}, {actions.shape[0]}, {next_states.shape[0]}"
                )
        if actions.shape[0] == 0:
            raise ValueError("an episode needs at least one transition")
        self._episodes.append(
            TransitionArrays(states.copy(), actions.copy(), np.array(next_states, copy=True))
        )
        self._cache.clear()

    def keep_first_episodes(self, count: int) -> None:
        """Drop every episode after the first ``count`` (a checkpoint's committed ones)."""
        if not 0 <= count <= self.num_episodes:
            raise ValueError(f"cannot keep {count} of {self.num_episodes} episodes")
        del self._episodes[count:]
        self._cache.clear()

    def episode(self, episode_index: int) -> TransitionArrays:
        """The transitions of one episode."""
        return self._episodes[episode_index]

    def train_arrays(self) -> TransitionArrays:
        """All transitions of the training episodes, concatenated in episode order.

        The arrays are cached until the next ``add_episode``: do not modify them in place.
        """
        return self._concatenated("train")

    def heldout_arrays(self) -> TransitionArrays:
        """All transitions of the held-out episodes (empty arrays when there are none)."""
        return self._concatenated("heldout")

    def all_arrays(self) -> TransitionArrays:
        """All transitions of every episode."""
        return self._concatenated("all")

    def save(self, path: str | os.PathLike) -> None:
        """Write the dataset to ``path`` exactly (a compressed ``.npz``, float32).

        An episode whose next states are its own states shifted by one (a trajectory, as
        the stepping loop records) stores only its final state, which halves the file.
        """
        everything = self.all_arrays()
        contiguous = np.array(
            [
                np.array_equal(episode.next_states[:-1], episode.states[1:])
                for episode in self._episodes
            ],
            dtype=bool,
        )
        explicit = [
            e.next_states for e, flag in zip(self._episodes, contiguous, strict=True) if not flag
        ]
        with open(path, "wb") as file:
            np.savez_compressed(
                file,
                format_version=np.array(DATASET_FORMAT_VERSION),
                state_dim=np.array(self.state_dim),
                action_dim=np.array(self.action_dim),
                heldout_fraction=np.array(self.heldout_fraction),
                episode_lengths=np.array(self.episode_lengths, dtype=np.int64),
                states=everything.states,
                actions=everything.actions,
                contiguous=contiguous,
                final_states=np.array(
                    [e.next_states[-1] for e in self._episodes], dtype=np.float32
                ).reshape(-1, self.state_dim),
                explicit_next_states=(
                    np.concatenate(explicit)
                    if explicit
                    else np.zeros((0, self.state_dim), np.float32)
                ),
            )

    @classmethod
    def load(cls, path: str | os.PathLike) -> TransitionDataset:
        """Read a dataset written by ``save``; ValueError names the file and the problem."""
        if not os.path.exists(path):
            raise FileNotFoundError(f"no dataset file at {path}")
        try:
            with np.load(path, allow_pickle=False) as archive:
                contents = {name: archive[name] for name in archive.files}
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as error:
            raise ValueError(f"{path}: not a readable dataset file ({error})") from error
        required = (
            "format_version",
            "state_dim",
            "action_dim",
            "heldout_fraction",
            "episode_lengths",
            "states",
            "actions",
            "contiguous",
            "final_states",
            "explicit_next_states",
        )
        if int(contents.get("format_version", -1)) == 1:
            required = (*required[:7], "next_states")
        missing = [name for name in required if name not in contents]
        if missing:
            raise ValueError(f"{path}: not a dataset file, missing {missing}")
        version = int(contents.get("format_version", -1))
        if version == 1 and "next_states" in contents:  # every next state stored
            lengths = contents["episode_lengths"]
            contents |= {
                "contiguous": np.zeros(len(lengths), dtype=bool),
                "final_states": contents["next_states"][np.cumsum(lengths) - 1],
                "explicit_next_states": contents["next_states"],
            }
            version = DATASET_FORMAT_VERSION
        if version != DATASET_FORMAT_VERSION:
            raise ValueError(
                f"{path}: dataset format version {version}, this code reads "
                f"{DATASET_FORMAT_VERSION}"
            )
        try:
            dataset = cls(
                int(contents["state_dim"]),
                int(contents["action_dim"]),
                heldout_fraction=float(contents["heldout_fraction"]),
            )
            lengths = contents["episode_lengths"].astype(np.int64)
            if (lengths < 1).any() or lengths.ndim != 1:
                raise ValueError("episode lengths must be positive")
            total = int(lengths.sum())
            for name in ("states", "actions"):
                if contents[name].shape[0] != total:
                    raise ValueError(f"{name} has {contents[name].shape[0]} rows, expected {total}")
            contiguous = contents["contiguous"].astype(bool)
            if contiguous.shape != lengths.shape or len(contents["final_states"]) != len(lengths):
                raise ValueError("per-episode entries do not match the episode count")
            boundaries = np.cumsum(lengths)[:-1]
            explicit = contents["explicit_next_states"]
            used = 0
            for index, (states, actions) in enumerate(
                zip(
                    np.split(contents["states"], boundaries),
                    np.split(contents["actions"], boundaries),
                    strict=True,
                )
            ):
                if contiguous[index]:
                    next_states = np.vstack([states[1:], contents["final_states"][index]])
                else:
                    next_states = explicit[used : used + len(states)]
                    used += len(states)
                dataset.add_episode(states, actions, next_states)
            if used != len(explicit):
                raise ValueError("explicit next states do not match the episodes")
        except ValueError as error:
            raise ValueError(f"{path}: inconsistent dataset file: {error}") from error
        return dataset

    def _concatenated(self, split: str) -> TransitionArrays:
        cached = self._cache.get(split)
        if cached is not None:
            return cached
        episodes = [
            episode
            for index, episode in enumerate(self._episodes)
            if split == "all" or self.is_heldout(index) == (split == "heldout")
        ]
        if episodes:
            arrays = TransitionArrays(
                *(np.concatenate(parts) for parts in zip(*episodes, strict=True))
            )
        else:
            arrays = TransitionArrays(
                np.zeros((0, self.state_dim), np.float32),
                np.zeros((0, self.action_dim), np.float32),
                np.zeros((0, self.state_dim), np.float32),
            )
        self._cache[split] = arrays
        return arrays


def _float_array(values: np.ndarray, name: str, width: int) -> np.ndarray:
    """``values`` as a finite float32 (rows, width) array."""
    array = np.asarray(values, dtype=np.float32)
    if array.ndim != 2 or array.shape[1] != width:
        raise ValueError(f"{name} must have shape (rows, {width}), got {array.shape}")
    if not np.isfinite(array).all():
        raise ValueError(f"{name} contains NaN or infinite values")
    return array
