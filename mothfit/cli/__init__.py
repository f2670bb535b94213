"""The command-line tools, kept apart from the library they drive.

Each module here is the command line of one ``python -m mothfit.X`` tool: it parses the
arguments, checks its output folder before any work, calls one library function and prints
what it returns (:func:`mothfit.fit.estimation.estimate`, :func:`mothfit.refine.job.refine_theta_file`,
:func:`mothfit.evaluate.job.evaluate_theta_files`, :func:`mothfit.forests.study.study_forests`, ...).
``python -m mothfit.X`` runs ``mothfit/X/__main__.py`` (data, features, evaluate, refine,
forests) or the launcher ``mothfit/X.py`` (path, samples, synthetic), which holds only the
call of ``mothfit.cli.X.run``; no library module imports a command line. Every
``main(argv)`` raises :class:`mothfit.core.errors.InputError` on bad input, which ``run``
turns into one line on stderr and exit status 2.

=========================  ===========================================================
``python -m mothfit.path``       the regularization path, cross-validation, theta.json
``python -m mothfit.data``       convert a data folder to tables; describe one
``python -m mothfit.samples``    the state-action samples of a data folder
``python -m mothfit.features``   the feature audit and the raw feature table
``python -m mothfit.synthetic``  regenerate the embedded synthetic data set
``python -m mothfit.refine``     refine a theta.json (actor-critic, or the exact optimizer)
``python -m mothfit.evaluate``   evaluate theta files three ways (exact, damped, simulated)
``python -m mothfit.forests``    the artificial-forest study of Figs 8-9, as a resumable sweep
=========================  ===========================================================
"""
