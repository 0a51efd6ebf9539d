"""A trained robot, played back: its agent loaded from a run's checkpoint (:func:`load_agent`), an episode filmed
from its shoulder, its eye and its world model's prediction (:func:`film_episode`), and the film written as MP4 or
GIF (:func:`write_video`). ``python -m torchrl_cdd.play`` and the analyses use them; training uses the film for the
dashboard's behaviour video."""

from torchrl_cdd.playback.film import EpisodeFilm, film_episode, film_strip
from torchrl_cdd.playback.trained_agent import LoadedAgent, load_agent
from torchrl_cdd.playback.video_file import VideoError, check_video_path, write_video

__all__ = [
    "EpisodeFilm",
    "LoadedAgent",
    "VideoError",
    "check_video_path",
    "film_episode",
    "film_strip",
    "load_agent",
    "write_video",
]
