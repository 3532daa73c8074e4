"""Campaigns: many runs of the robot on Dask, one table (README "Campaigns").

`spec` reads and checks campaign files and expands them into runs keyed by an input hash;
`engine` runs them on a Dask cluster (a LocalCluster, or DASK_SCHEDULER's) with progress and
resume; `worker` is what a worker does for one run (a child process, a timeout, one row);
`child` is that child; `table` writes results.parquet/results.csv, `report` the HTML page.
"""
