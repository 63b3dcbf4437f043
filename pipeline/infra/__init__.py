"""Infrastructure every stage shares and none of it computes: the stage plumbing
(:mod:`~pipeline.infra.workflow`: config in, metrics file and tracking out, with the peak
memory of :mod:`~pipeline.infra.memwatch`), MLflow tracking (:mod:`~pipeline.infra.tracking`),
work distribution over serial, process-pool and Ray backends (:mod:`~pipeline.infra.executor`,
:mod:`~pipeline.infra.executor_ray`), hash-keyed resumable shards
(:mod:`~pipeline.infra.shards`), temp-then-rename writes (:mod:`~pipeline.infra.atomic`) and
progress bars (:mod:`~pipeline.infra.progress`).  Besides the standard library and tqdm
(mlflow and ray imported lazily) it imports only :mod:`pipeline.config` from this project;
it must import nothing from the domain packages (scene, planning, sim, tasks, policy,
runtime, scenegraph, eval, aggregate, train, data), which import it, never the reverse.
"""
