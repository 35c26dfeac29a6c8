"""Deployments: the model of a deployment file and its checks, the file alone
(:mod:`genomz.deploy.model`), its specs resolved and checked against (:mod:`genomz.deploy.resolve`),
and the launcher that runs one (:mod:`genomz.deploy.launch`); the ``check`` and ``launch`` verbs
are in :mod:`genomz.cli.deploy` (docs/deployment.md)."""

from genomz.deploy.model import Deployment, DeploymentError, load

__all__ = ["Deployment", "DeploymentError", "load"]
