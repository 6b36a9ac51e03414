/****************************************************************************
* fairspline-meshlab-run: a small meshlabserver for MeshLab 2025.07.         *
* GPL-3.0-or-later.                                                          *
*                                                                            *
* MeshLab 2022+ ships no meshlabserver. This host does what it did, through  *
* the built libmeshlab-common's own PluginManager, MeshDocument, FilterScript*
* and I/O plugins: load plugins, open a mesh, apply filters (by pymeshlab    *
* name with name=value parameters, or a FilterScript), save layers, and      *
* print a JSON summary (layers, output values, log) on stdout.               *
*                                                                            *
*   fairspline-meshlab-run --plugins DIR [--plugin FILE] -i MESH             *
*       [-s SCRIPT.mlx | -f FILTER [name=value ...]] [-o OUT] [--save-all DIR]*
*       [--cancel-after SECONDS] [--list]                                    *
*                                                                            *
* Enum values are given by name or index, lengths (RichPercentage) as an     *
* absolute value or "N%". --cancel-after makes the progress callback return  *
* false after that long, as a host's cancel button would. Exit 0 on success, *
* 1 when a filter fails (the document is then reported as it is), 2 on usage.*
****************************************************************************/
#include <common/GLLogStream.h>
#include <common/filterscript.h>
#include <common/globals.h>
#include <common/mlexception.h>
#include <common/ml_document/mesh_document.h>
#include <common/parameters/rich_parameter_list.h>
#include <common/plugins/interfaces/filter_plugin.h>
#include <common/plugins/plugin_manager.h>
#include <common/utilities/load_save.h>

#include <QCoreApplication>
#include <QDir>
#include <QElapsedTimer>
#include <QFileInfo>
#include <QJsonArray>
#include <QJsonDocument>
#include <QJsonObject>

#include <cstdio>
#include <iostream>

namespace {

QElapsedTimer runClock;
double cancelAfter = -1;

bool progress(const int pos, const char *str)
{
	std::fprintf(stderr, "[%3d%%] %s\n", pos, str);
	return !(cancelAfter >= 0 && runClock.elapsed() > cancelAfter * 1000);
}

[[noreturn]] void usage(const QString &why)
{
	std::cerr << "fairspline-meshlab-run: " << why.toStdString()
	          << "\nusage: fairspline-meshlab-run --plugins DIR [--plugin FILE] -i MESH "
	             "[-s SCRIPT.mlx | -f FILTER [name=value ...]] [-o OUT] [--save-all DIR] "
	             "[--cancel-after SECONDS] [--list]\n";
	std::exit(2);
}

/** Sets one parameter from its text, by the parameter's MeshLab type. */
void setFromText(RichParameter &p, const QString &text)
{
	bool ok = true;
	if (p.isOfType<RichBool>()) {
		const QString t = text.toLower();
		ok = t == "true" || t == "false" || t == "1" || t == "0";
		p.setValue(BoolValue(t == "true" || t == "1"));
	} else if (p.isOfType<RichInt>()) {
		p.setValue(IntValue(text.toInt(&ok)));
	} else if (p.isOfType<RichEnum>()) {
		const RichEnum &e = dynamic_cast<const RichEnum &>(p);
		int k = e.enumvalues.indexOf(text);
		if (k < 0)
			k = text.toInt(&ok);
		ok = ok && k >= 0 && k < e.enumvalues.size();
		p.setValue(IntValue(k));
	} else if (p.isOfType<RichPercentage>()) {
		const RichPercentage &r = dynamic_cast<const RichPercentage &>(p);
		if (text.endsWith('%')) {
			const double perc = text.chopped(1).toDouble(&ok);
			p.setValue(FloatValue(r.min + (r.max - r.min) * perc / 100));
		} else {
			p.setValue(FloatValue(text.toDouble(&ok)));
		}
	} else if (p.isOfType<RichFloat>() || p.isOfType<RichDynamicFloat>()) {
		p.setValue(FloatValue(text.toDouble(&ok)));
	} else if (p.isOfType<RichString>()) {
		p.setValue(StringValue(text));
	} else {
		usage("parameter " + p.name() + " has a type this host does not set (" + p.stringType() + ")");
	}
	if (!ok)
		usage("parameter " + p.name() + ": '" + text + "' is not a valid " + p.stringType());
}

QJsonValue toJson(const QVariant &v)
{
	if (v.canConvert<Eigen::VectorXd>() && v.userType() == qMetaTypeId<Eigen::VectorXd>()) {
		QJsonArray a;
		const Eigen::VectorXd vec = v.value<Eigen::VectorXd>();
		for (int i = 0; i < vec.size(); ++i)
			a.append(vec[i]);
		return a;
	}
	return QJsonValue::fromVariant(v);
}

QJsonArray layersJson(const MeshDocument &md)
{
	QJsonArray layers;
	for (const MeshModel &m : md.meshIterator()) {
		QJsonObject o;
		o["id"] = int(m.id());
		o["label"] = m.label();
		o["vertices"] = m.cm.vn;
		o["faces"] = m.cm.fn;
		o["edges"] = m.cm.en;
		o["vertex_color"] = m.hasDataMask(MeshModel::MM_VERTCOLOR);
		o["vertex_quality"] = m.hasDataMask(MeshModel::MM_VERTQUALITY);
		o["current"] = md.mm() == &m;
		layers.append(o);
	}
	return layers;
}

FilterPlugin *findFilter(PluginManager &pm, const QString &name, QAction *&action, bool byPythonName)
{
	for (FilterPlugin *fp : pm.filterPluginIterator())
		for (QAction *a : fp->actions())
			if ((byPythonName ? fp->pythonFilterName(a) : fp->filterName(a)) == name) {
				action = a;
				return fp;
			}
	return nullptr;
}

/** Applies one filter as MeshLab does; returns its output values (throws MLException on failure). */
std::map<std::string, QVariant> apply(FilterPlugin *fp, QAction *action, const RichParameterList &rpl,
                                      MeshDocument &md)
{
	QStringList missing;
	if (md.mm() && !fp->isFilterApplicable(action, *md.mm(), missing))
		throw MLException("the current mesh does not have " + missing.join(", "));
	if (md.mm())
		md.mm()->updateDataMask(fp->getRequirements(action));
	md.meshDocStateData().clear();
	md.meshDocStateData().create(md);
	md.setBusy(true);
	fp->setLog(&md.Log);  // as the GUI does: the plugin's log lines go to the document's log
	unsigned int post = MeshModel::MM_UNKNOWN;
	runClock.start();
	try {
		std::map<std::string, QVariant> out = fp->applyFilter(action, rpl, md, post, progress);
		md.setBusy(false);
		return out;
	} catch (...) {
		md.setBusy(false);
		throw;
	}
}

}  // namespace

int main(int argc, char *argv[])
{
	QCoreApplication app(argc, argv);
	QStringList args = app.arguments();
	args.removeFirst();
	QStringList pluginDirs, pluginFiles, assignments;
	QString input, script, filter, output, saveAll;
	bool list = false;
	for (int i = 0; i < args.size(); ++i) {
		const QString a = args[i];
		auto next = [&]() -> QString {
			if (i + 1 >= args.size())
				usage(a + " needs a value");
			return args[++i];
		};
		if (a == "--plugins") pluginDirs << next();
		else if (a == "--plugin") pluginFiles << next();
		else if (a == "-i") input = next();
		else if (a == "-s") script = next();
		else if (a == "-f") filter = next();
		else if (a == "-o") output = next();
		else if (a == "--save-all") saveAll = next();
		else if (a == "--cancel-after") cancelAfter = next().toDouble();
		else if (a == "--list") list = true;
		else if (!filter.isEmpty() && a.contains('=')) assignments << a;
		else usage("unknown argument " + a);
	}
	if (pluginDirs.isEmpty() && pluginFiles.isEmpty())
		usage("give --plugins DIR (MeshLab's plugin folder) or --plugin FILE");

	PluginManager &pm = meshlab::pluginManagerInstance();
	for (const QString &d : pluginDirs)
		pm.loadPlugins(QDir(d));
	for (const QString &f : pluginFiles) {
		try {
			pm.loadPlugin(QFileInfo(f).absoluteFilePath());
		} catch (const MLException &e) {
			std::cerr << "fairspline-meshlab-run: cannot load " << f.toStdString() << ": " << e.what() << "\n";
			return 1;
		}
	}
	QJsonObject summary;
	summary["meshlab_version"] = QString::fromStdString(meshlab::meshlabVersion());
	if (list) {
		QJsonArray filters;
		for (FilterPlugin *fp : pm.filterPluginIterator())
			for (QAction *a : fp->actions()) {
				QJsonObject o;
				o["plugin"] = fp->pluginName();
				o["name"] = fp->filterName(a);
				o["python_name"] = fp->pythonFilterName(a);
				o["class"] = int(fp->getClass(a));
				filters.append(o);
			}
		summary["filters"] = filters;
	}

	MeshDocument md;
	int status = 0;
	if (!input.isEmpty()) {
		try {
			meshlab::loadMeshWithStandardParameters(input, md, progress);
		} catch (const MLException &e) {
			std::cerr << "fairspline-meshlab-run: cannot open " << input.toStdString() << ": " << e.what() << "\n";
			return 1;
		}
	}
	QJsonArray runs;
	try {
		std::vector<std::pair<QString, RichParameterList>> todo;  // (filter name, given parameters)
		if (!filter.isEmpty()) {
			todo.push_back({filter, RichParameterList()});
		} else if (!script.isEmpty()) {
			FilterScript fs;
			if (!fs.open(script))
				throw MLException("cannot read the FilterScript " + script);
			for (const FilterNameParameterValuesPair &p : fs)
				todo.push_back({p.first, p.second});
		}
		for (auto &job : todo) {
			QAction *action = nullptr;
			FilterPlugin *fp = findFilter(pm, job.first, action, !filter.isEmpty());
			if (!fp)
				throw MLException("no loaded plugin has a filter called '" + job.first + "'");
			RichParameterList rpl = md.mm() ? fp->initParameterList(action, md) : RichParameterList();
			for (const RichParameter &given : job.second)  // a FilterScript's values, as pymeshlab takes them
				if (rpl.hasParameter(given.name()))
					rpl.setValue(given.name(), given.value());
			for (const QString &kv : assignments) {
				const QString key = kv.section('=', 0, 0), value = kv.section('=', 1);
				if (!rpl.hasParameter(key))
					usage(fp->filterName(action) + " has no parameter " + key);
				setFromText(rpl.getParameterByName(key), value);
			}
			QJsonObject run;
			run["filter"] = fp->pythonFilterName(action);
			const std::map<std::string, QVariant> out = apply(fp, action, rpl, md);
			QJsonObject values;
			for (const auto &kv : out)
				values[QString::fromStdString(kv.first)] = toJson(kv.second);
			run["output_values"] = values;
			runs.append(run);
		}
	} catch (const MLException &e) {
		std::cerr << "fairspline-meshlab-run: filter failed: " << e.what() << "\n";
		summary["error"] = QString(e.what());
		status = 1;
	}
	summary["runs"] = runs;
	summary["layers"] = layersJson(md);
	QStringList logLines;
	md.Log.print(logLines);
	summary["log"] = QJsonArray::fromStringList(logLines);
	try {
		if (!output.isEmpty() && md.mm())
			meshlab::saveMeshWithStandardParameters(output, *md.mm());
		if (!saveAll.isEmpty()) {
			QDir().mkpath(saveAll);
			for (MeshModel &m : md.meshIterator())
				meshlab::saveMeshWithStandardParameters(
					QDir(saveAll).filePath(QString("%1_%2.ply").arg(m.id()).arg(m.label())), m);
		}
	} catch (const MLException &e) {
		std::cerr << "fairspline-meshlab-run: cannot save: " << e.what() << "\n";
		status = 1;
	}
	std::cout << QJsonDocument(summary).toJson().toStdString();
	return status;
}
