"""Hosting one component: control context, exec tasks, activity state machines, clocks."""
