"""What every layer shares and none owns: atomic writes and locks of files that several processes
may write (files.py), and a job's progress on stderr (progress.py). Standard library only; imports
nothing of smarobot."""
