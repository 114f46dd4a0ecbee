"""Sensors on other hosts: hilloc nodes publish frames over Eclipse Zenoh, the service subscribes."""
