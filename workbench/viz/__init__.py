"""Pictures and videos: composed video frames, cell videos, depth colour maps, episode contact sheets."""
