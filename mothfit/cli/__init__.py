"""The command-line tools, kept apart from the library they drive.

Each module here is the command line of one ``python -m mothfit.X`` tool: it parses the
arguments, checks its outputs and memory before any work, calls library functions and
prints. ``mothfit.X`` itself ends in a two-line footer that runs ``mothfit.cli.X.run`` when
executed as a script, so that ``python -m mothfit.X`` keeps working while no library module
imports a command line. Every ``main(argv)`` raises :class:`mothfit.core.errors.InputError` on bad
input, which ``run`` turns into one line on stderr and exit status 2.

=========================  ===========================================================
``python -m mothfit.path``       the regularization path, cross-validation, theta.json
``python -m mothfit.data``       convert a data folder to tables; describe one
``python -m mothfit.samples``    the state-action samples of a data folder
``python -m mothfit.features``   the feature audit and the raw feature table
``python -m mothfit.synthetic``  regenerate the embedded synthetic data set
``python -m mothfit.refine``     refine a theta.json (actor-critic, or the exact optimizer)
``python -m mothfit.evaluate``   evaluate theta files three ways (exact, damped, simulated)
=========================  ===========================================================
"""
