"""Floor 5: station or LCM bus + controller -> Simulator -> run folder
(``simulation``, ``lockstep``, ``replay``, ``run_folder``, ``bench``) and
independent runs on Dask (``cluster``, ``workers``)."""
