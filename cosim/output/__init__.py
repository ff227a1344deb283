"""What a run leaves behind: results files, summaries, plots, progress."""
