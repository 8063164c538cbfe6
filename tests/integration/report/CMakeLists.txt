# The campaign report (issue 9): scripts/report/make_report.py on fixtures of real campaign and
# benchmark output, and the page checked in headless Chromium (scripts/report/check_report.sh).
set(report_work ${CMAKE_CURRENT_BINARY_DIR}/report_work)
add_test(NAME report_generator_test
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/test_make_report.py
          ${PROJECT_SOURCE_DIR} $<TARGET_FILE:lidar-hil-campaign> ${report_work})
add_test(NAME report_browser_test
  COMMAND ${PROJECT_SOURCE_DIR}/scripts/report/check_report.sh ${report_work}/report --no-screenshot)
set_tests_properties(report_generator_test PROPERTIES LABELS integration TIMEOUT 120
  FIXTURES_SETUP report_page)
set_tests_properties(report_browser_test PROPERTIES LABELS integration TIMEOUT 180
  FIXTURES_REQUIRED report_page)
# The browser check must fail on a page whose image does not load.
add_test(NAME report_browser_sees_a_broken_image_test
  COMMAND bash -c "rm -rf '${report_work}/broken' && cp -r '${report_work}/report' '${report_work}/broken' && rm '${report_work}/broken/table2.png' && ! '${PROJECT_SOURCE_DIR}/scripts/report/check_report.sh' '${report_work}/broken'")
set_tests_properties(report_browser_sees_a_broken_image_test PROPERTIES LABELS integration
  TIMEOUT 180 FIXTURES_REQUIRED report_page)
