# deploy/: the manifests checked against each other and the code (no
# cluster or Docker daemon needed), the checker's own self-test, and the
# HEALTHCHECK's probe against a real server.
set(TRANSEG_IMAGE_BINARIES
  --binary $<TARGET_FILE:transeg-server>
  --binary $<TARGET_FILE:transeg-health>
  --binary $<TARGET_FILE:transeg>)
add_test(NAME deploy_manifests_test
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/validate_manifests.py
          --repo ${PROJECT_SOURCE_DIR} ${TRANSEG_IMAGE_BINARIES}
  WORKING_DIRECTORY "${PROJECT_SOURCE_DIR}")
add_test(NAME deploy_manifests_self_test
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/validate_manifests.py
          --repo ${PROJECT_SOURCE_DIR} ${TRANSEG_IMAGE_BINARIES} --self-test
  WORKING_DIRECTORY "${PROJECT_SOURCE_DIR}")
set_tests_properties(deploy_manifests_test deploy_manifests_self_test
  PROPERTIES LABELS unit TIMEOUT 120)

add_test(NAME health_probe_test
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/health_probe_test.sh
          $<TARGET_FILE:transeg-server> $<TARGET_FILE:transeg-health>
  WORKING_DIRECTORY "${PROJECT_SOURCE_DIR}")
transeg_test_timeout(health_probe_timeout 120)
set_tests_properties(health_probe_test PROPERTIES LABELS integration
  TIMEOUT ${health_probe_timeout})
