# flap_ros: `make test` runs the whole suite, `make demo` runs the demo. Both create .venv when missing.
PYTHON ?= python3
VENV   ?= .venv
PY      = $(VENV)/bin/python
STAMP   = $(VENV)/.flap_ros_installed
PROFILE = $(CURDIR)/config/dds/localhost_fastdds.xml
# localhost-only DDS for every process started from here (see config/dds/)
DDS_ENV = FASTDDS_DEFAULT_PROFILES_FILE=$(PROFILE) FASTRTPS_DEFAULT_PROFILES_FILE=$(PROFILE) \
          ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT ROS_DOMAIN_ID=$(DOMAIN) RMW_IMPLEMENTATION=rmw_fastrtps_cpp
CFD    ?= ../shared/data/cfd_bumblebee_forward_wabbit
# the ROS_DOMAIN_ID of every process started from here (`make demo DOMAIN=52`: one per concurrent run)
DOMAIN ?= 47

.PHONY: install test demo bench clean

$(STAMP): setup.py setup.cfg package.xml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --disable-pip-version-check --upgrade pip "setuptools<80" wheel
	$(PY) -m pip install -q --disable-pip-version-check -e ".[ros-pypi,test,gym]"
	touch $(STAMP)

install: $(STAMP)

test: $(STAMP)
	$(DDS_ENV) $(PY) -m pytest -q tests

DEMO_SCENARIO ?= gust_1cos

# the flight demo: every node its own process, a 1-cos gust, a bag and a report in demo_out/
demo: $(STAMP)
	rm -rf demo_out/$(DEMO_SCENARIO) demo_out/$(DEMO_SCENARIO).logs
	$(DDS_ENV) $(VENV)/bin/flap-ros sim --scenario $(DEMO_SCENARIO) --bag demo_out/$(DEMO_SCENARIO) \
	    --report demo_out/report.json

bench: $(STAMP)
	@for b in bench/*.py; do echo "== $$b"; $(DDS_ENV) $(PY) $$b; done

clean:
	rm -rf $(VENV) build install log demo_out .pytest_cache
