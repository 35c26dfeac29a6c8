"""Deployments: the model of a deployment file and its checks (:mod:`genomz.deploy.model`), and
the launcher that runs one (:mod:`genomz.deploy.launch`); the ``check`` and ``launch`` verbs are
in :mod:`genomz.cli.deploy` (docs/deployment.md)."""

from genomz.deploy.model import Deployment, DeploymentError, load

__all__ = ["Deployment", "DeploymentError", "load"]
