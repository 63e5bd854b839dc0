"""scc/sil: the launcher of `scc sil`: the process graph, docker-compose from it, a run's secrets,
the supervisor of the processes and the run itself. No SIL process imports it."""
