"""Episodes played back and filmed: one episode of a policy played without learning (:func:`run_episode`), filmed
from the robot's shoulder, its eye and its world model's prediction (:func:`film_episode`), and the film written as
MP4 or GIF (:func:`write_video`). Training plays its evaluation episodes and films the dashboard's behaviour video
with them; ``python -m torchrl_cdd.play`` plays a trained robot loaded from a run
(:func:`~torchrl_cdd.trainers.trained_agent.load_agent`). Nothing here imports the trainers."""

from torchrl_cdd.playback.episode import EpisodeOutcome, run_episode
from torchrl_cdd.playback.film import EpisodeFilm, film_episode, film_strip
from torchrl_cdd.playback.video_file import VideoError, check_video_path, write_video

__all__ = [
    "EpisodeFilm",
    "EpisodeOutcome",
    "VideoError",
    "check_video_path",
    "film_episode",
    "film_strip",
    "run_episode",
    "write_video",
]
