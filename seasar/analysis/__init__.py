"""Reading run logs: mission metrics, the mission plot, replay into Rerun (live and from a log)."""
